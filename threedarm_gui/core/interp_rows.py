"""Linear interpolation of (N, 3) readings at many times in one compiled pass.

The pairing of an 8-hour session interpolates the forearm's nine channels at millions of
upper-sensor times; ``np.interp`` per channel repeats the same binary search nine times.
:func:`interp_columns` takes the search result once and evaluates numpy's formula for
every channel, operation for operation (no fast-math: no fused multiply-add, no
reassociation), so its values are bit-identical to ``np.interp``'s on finite inputs
(checked in ``tests/core/test_interp_rows.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.jit import jit

Array = NDArray[np.float64]


@jit
def interp_columns(
    x: Array, xp: Array, after: NDArray[np.int64], fp: Array, rows: NDArray[np.int64], out: Array
) -> None:
    """``out[i, c] = np.interp(x[i], xp, fp[rows, c])`` for every row ``i`` of ``x`` (N,) and
    column ``c`` of ``fp`` (M, C).

    ``xp`` (K,) increasing sample times (s) with ``K ≥ 1``; ``after`` (N,) the
    ``np.searchsorted(xp, x, side="left")`` of ``x``; ``rows`` (K,) the rows of ``fp`` that
    ``xp`` belongs to (so a subset of samples needs no copy); ``out`` (N, C). Outside
    ``xp`` the end values are held, as ``np.interp`` does."""
    k = xp.shape[0]
    n_col = fp.shape[1]
    for i in range(x.shape[0]):
        b = after[i]
        xi = x[i]
        if b >= k:  # past the last sample (np.interp: the last value)
            r = rows[k - 1]
            for c in range(n_col):
                out[i, c] = fp[r, c]
        elif xp[b] == xi or b == 0:  # on a sample, or before the first one
            r = rows[b]
            for c in range(n_col):
                out[i, c] = fp[r, c]
        else:  # xp[b - 1] < xi < xp[b]: numpy's slope * (x − x_j) + f_j
            r0, r1 = rows[b - 1], rows[b]
            x0 = xp[b - 1]
            dx = xp[b] - x0
            for c in range(n_col):
                f0, f1 = fp[r0, c], fp[r1, c]
                slope = (f1 - f0) / dx
                v = slope * (xi - x0) + f0
                if v != v:  # an infinite value: numpy tries from the other end
                    v = slope * (xi - xp[b]) + f1
                    if v != v and f0 == f1:
                        v = f0
                out[i, c] = v
