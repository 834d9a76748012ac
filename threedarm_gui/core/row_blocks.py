"""Long per-row computations in blocks of rows: the same results, a fraction of the memory.

A row-wise numpy expression over millions of rows (an 8-hour session) makes several
full-length temporaries; run block by block it makes them only as long as one block, and
they stay in the CPU caches. Only for computations whose row i depends on row i alone (or
that carry their state from block to block themselves).
"""

from __future__ import annotations

from collections.abc import Iterator

#: Rows per block: large enough that the per-block overhead is negligible and the compiled
#: row loops of ``core.quaternion`` (from 4096 rows) are used as on the whole array.
BLOCK_ROWS = 1 << 16


def row_blocks(n: int, block: int | None = None) -> Iterator[slice]:
    """Slices covering ``range(n)`` in order, each ``block`` rows long (default
    ``BLOCK_ROWS``), the last one up to twice that (no short tail block); one slice of all
    rows when ``n <= 2 * block``."""
    block = block or BLOCK_ROWS
    start = 0
    while n - start > 2 * block:
        yield slice(start, start + block)
        start += block
    yield slice(start, n)
