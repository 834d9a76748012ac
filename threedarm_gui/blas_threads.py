"""One BLAS thread per process, unless the user set it: call before numpy is imported.

The numeric code's linear algebra works on small matrices (a few thousand rows, tens of
columns), where OpenBLAS's own threads only spin: on the 2-core machine they cost a batch
run a fifth of its CPU time and made two jobs slower than one (``benchmarks/bench_batch.py``).
The entry points (``threedarm``, ``threedarm-gui``) call this first; a library user's
process is left as it is. ``OPENBLAS_NUM_THREADS`` or ``MKL_NUM_THREADS`` set in the
environment win.
"""

from __future__ import annotations

import os

#: The variables the BLAS builds numpy and scipy ship with read at their first import.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
