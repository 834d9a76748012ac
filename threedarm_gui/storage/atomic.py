"""Atomic file replacement: write ``NAME.tmp``, flush and fsync it, then rename over NAME.

A reader (or a crash) sees either the old file or the complete new one, never half.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


@contextlib.contextmanager
def atomic_binary_writer(path: Path) -> Iterator[BinaryIO]:
    """Open ``path`` for writing through a temporary file renamed into place on success."""
    tmp = path.with_name(path.name + ".tmp")
    f = open(tmp, "wb")
    try:
        yield f
        f.flush()
        os.fsync(f.fileno())
        f.close()
        os.replace(tmp, path)
    except BaseException:
        f.close()
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically."""
    with atomic_binary_writer(path) as f:
        f.write(text.encode("utf-8"))
