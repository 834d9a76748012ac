"""The one exception type for session files that cannot be read as they are."""

from __future__ import annotations

import os
from pathlib import Path


class SessionFormatError(ValueError):
    """A session (or sidecar) file that breaks the format.

    ``str()`` is one line: ``NAME.csv:123: column gz: 'abc' is not a number`` (the line is
    left out when the problem concerns the whole file).
    """

    def __init__(self, path: str | os.PathLike[str], line: int | None, reason: str) -> None:
        self.path = Path(path)
        self.line = line
        self.reason = reason
        where = self.path.name if line is None else f"{self.path.name}:{line}"
        super().__init__(f"{where}: {reason}")
