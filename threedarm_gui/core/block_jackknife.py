"""Standard errors of a least-squares fit from a jackknife over blocks of its windows.

The fits of the self-calibrations have residuals correlated in time (within a window, and
across neighbouring ones), which the Jacobian's normal matrix does not see. Leaving each
block of windows out in turn, and letting the fit take one Gauss-Newton step from its
solution without them, gives the spread of the solution that those errors cause."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def block_jackknife_std(jac: Array, r: Array, n_windows: int, blocks: int) -> Array:
    """Standard errors (P,) of the parameters from the Jacobian ``jac`` (R, P) and the
    residuals ``r`` (R,) at the solution, whose rows are ``n_windows`` windows of equal
    size in order; ``blocks`` blocks of consecutive windows are left out in turn."""
    rows = r.size // n_windows
    parts = np.array_split(np.arange(n_windows), blocks)
    steps = []
    for b in parts:
        keep = np.setdiff1d(np.arange(n_windows), b)
        sel = (keep[:, None] * rows + np.arange(rows)[None, :]).reshape(-1)
        steps.append(np.linalg.lstsq(jac[sel], -r[sel], rcond=None)[0])
    k = len(parts)
    s = np.array(steps)
    out: Array = np.sqrt((k - 1) / k * np.sum((s - s.mean(axis=0)) ** 2, axis=0))
    return out
