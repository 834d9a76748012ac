"""Whether the numeric core may run half of a long computation in a second thread.

The joint angles, the repetitions and the hourly exposure of a long session each split
their work over two threads (numpy's and scipy's loops release the GIL), which on two cores
cuts their time by about a third. A process pool that already keeps every core busy
(``threedarm batch --jobs N``) turns this off in its workers: a second thread would only
compete for the cores the pool fills.
"""

from __future__ import annotations

import os

#: Set False by a worker of a process pool (see the module doc).
enabled = True


def allowed() -> bool:
    """A second thread may be used: not turned off, and more than one CPU."""
    return enabled and (os.cpu_count() or 1) >= 2
