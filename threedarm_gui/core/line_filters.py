"""``scipy.ndimage``'s one-dimensional filters along axis 0, in numpy, bit for bit.

Why: importing ``scipy.ndimage`` costs every ``threedarm process`` about 0.09 s, and the
tracking path needs only three of its functions on short arrays. Each one here follows the
C line-buffer algorithm of ``scipy/ndimage/src/ni_filters.c`` (the line extended by
``size // 2`` samples before and ``size - size // 2 - 1`` after, the same order of the
floating-point operations), so the results are identical to scipy's, not merely close;
``tests/core/test_line_filters.py`` checks that against scipy on random data.

Arrays are (N,) or (N, k) float64; the filters run along axis 0 with origin 0. ``mode``:
``"nearest"`` (the edge sample repeated) or ``"reflect"`` (``d c b a | a b c d``, scipy's
default).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.int32]

_PAD = {"nearest": "edge", "reflect": "symmetric"}


def _extended(x: Array, size: int, mode: str) -> Array:
    if mode not in _PAD:
        raise ValueError(f"mode must be 'nearest' or 'reflect', got {mode!r}")
    before = size // 2
    after = size - before - 1
    widths = [(before, after)] + [(0, 0)] * (x.ndim - 1)
    out: Array = np.pad(x, widths, mode=_PAD[mode])  # type: ignore[call-overload]
    return out


def uniform_filter_rows(x: ArrayLike, size: int, mode: str = "reflect") -> Array:
    """Mean over ``size`` samples centred on each (``scipy.ndimage.uniform_filter1d`` with
    ``axis=0``): the first window summed in order, then the running sum of
    ``new − old``, each divided by ``size``."""
    a = np.asarray(x, dtype=np.float64)
    if size < 1:
        raise ValueError(f"size must be at least 1, got {size}")
    if a.shape[0] == 0:
        return a.copy()
    xe = _extended(a, size, mode)
    first = np.add.accumulate(xe[:size], axis=0)[-1]
    steps = xe[size:] - xe[:-size]
    out: Array = np.add.accumulate(np.concatenate([first[None], steps]), axis=0) / size
    return out


def correlate_rows(x: ArrayLike, weights: ArrayLike, mode: str = "reflect") -> Array:
    """``out[i] = Σ_j w[j] x[i + j − size // 2]`` (``scipy.ndimage.correlate1d`` with
    ``axis=0``), with scipy's shortcuts for an odd filter that is symmetric or antisymmetric
    to within machine epsilon, and its order of the sums."""
    a = np.asarray(x, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64).ravel()
    size = len(w)
    if size < 1:
        raise ValueError("no weights")
    if a.shape[0] == 0:
        return a.copy()
    s1 = size // 2
    s2 = size - s1 - 1
    xe = _extended(a, size, mode)
    n = a.shape[0]

    def at(j: int) -> Array:  # the input shifted by j samples
        return xe[s1 + j : s1 + j + n]

    def fw(j: int) -> float:  # the weight of shift j
        return float(w[s1 + j])

    eps = float(np.finfo(np.float64).eps)
    symmetric = 0
    if size & 1:
        if all(abs(fw(i) - fw(-i)) <= eps for i in range(1, s1 + 1)):
            symmetric = 1
        elif all(abs(fw(i) + fw(-i)) <= eps for i in range(1, s1 + 1)):
            symmetric = -1
    if symmetric != 0:
        out = at(0) * fw(0)
        for j in range(-s1, 0):
            pair = at(j) + at(-j) if symmetric > 0 else at(j) - at(-j)
            out = out + pair * fw(j)
        return out
    out = at(s2) * fw(s2)
    for j in range(-s1, s2):
        out = out + at(j) * fw(j)
    return out


def label_runs(mask: ArrayLike) -> tuple[IntArray, int]:
    """The runs of True in a 1-D ``mask`` numbered 1, 2, … in order (0 elsewhere), and their
    count (``scipy.ndimage.label`` of a 1-D array)."""
    m = np.asarray(mask, dtype=bool).ravel()
    starts = m & ~np.concatenate([[False], m[:-1]])
    labels = np.cumsum(starts).astype(np.int32)
    labels[~m] = 0
    return labels, int(starts.sum())
