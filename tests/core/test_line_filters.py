"""The numpy versions of scipy.ndimage's 1-D filters give scipy's results bit for bit
(the tracking path uses them so as not to import scipy.ndimage)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import correlate1d, label, uniform_filter1d

from threedarm_gui.core.line_filters import correlate_rows, label_runs, uniform_filter_rows
from threedarm_gui.core.swing_calibration.signals import _savgol_rows

RNG = np.random.default_rng(7)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b))


@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 5000])
@pytest.mark.parametrize("mode", ["nearest", "reflect"])
def test_the_moving_mean_is_scipys(n: int, mode: str) -> None:
    x = RNG.normal(scale=10.0, size=(n, 3))
    for size in (1, 2, 3, 5, 10, 11, 50, 201):
        assert _same(uniform_filter_rows(x, size, mode), uniform_filter1d(x, size, 0, mode=mode))
    assert _same(uniform_filter_rows(x[:, 0], 9, mode), uniform_filter1d(x[:, 0], 9, mode=mode))


@pytest.mark.parametrize("n", [3, 4, 100, 5000])
@pytest.mark.parametrize("mode", ["nearest", "reflect"])
def test_the_correlation_is_scipys(n: int, mode: str) -> None:
    x = RNG.normal(size=(n, 3))
    weights = [
        np.array([0.1, 0.2, 0.4, 0.2, 0.1]),  # symmetric
        np.array([-0.3, -0.1, 0.0, 0.1, 0.3]),  # antisymmetric
        RNG.normal(size=7),
        RNG.normal(size=4),
        np.array([2.0]),
    ]
    for m in (5, 11, 21):  # the Savitzky-Golay rows the swing calibration uses
        value, dv = _savgol_rows(m, 0.01)
        weights += [value[m // 2], dv[m // 2]]
    for w in weights:
        assert _same(correlate_rows(x, w, mode), correlate1d(x, w, axis=0, mode=mode)), len(w)


def test_runs_are_labelled_as_scipy_does() -> None:
    for mask in (RNG.random(500) > 0.6, np.zeros(5, bool), np.ones(4, bool), np.array([True])):
        ours, n = label_runs(mask)
        theirs, m = label(mask)
        assert n == m and np.array_equal(ours, theirs)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="mode"):
        uniform_filter_rows(np.zeros(3), 2, "wrap")
    with pytest.raises(ValueError, match="size"):
        uniform_filter_rows(np.zeros(3), 0)
    assert uniform_filter_rows(np.zeros((0, 3)), 5).shape == (0, 3)
