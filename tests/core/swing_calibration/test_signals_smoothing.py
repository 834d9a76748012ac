"""The calibrations' Savitzky–Golay smoothing and derivative (numpy, no ``scipy.signal``
import) against ``scipy.signal.savgol_filter`` with ``mode="interp"``, edges included."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from threedarm_gui.core.swing_calibration.signals import odd_window, smooth_and_derivative


@pytest.mark.parametrize(
    ("rows", "dt", "window_s"),
    [(5000, 0.01, 0.1), (301, 0.02, 0.25), (7, 0.01, 0.1), (6, 0.01, 1.0)],
)
def test_it_is_savgol_filter_in_interp_mode(rows: int, dt: float, window_s: float) -> None:
    x = np.cumsum(np.random.default_rng(rows).normal(size=(rows, 3)), axis=0)
    s, d = smooth_and_derivative(x, dt, window_s)
    n = min(odd_window(window_s, dt, minimum=5), rows - (1 - rows % 2))
    s0 = savgol_filter(x, n, 3, deriv=0, axis=0, mode="interp")
    d0 = savgol_filter(x, n, 3, deriv=1, delta=dt, axis=0, mode="interp")
    assert np.allclose(s, s0, rtol=0, atol=1e-10 * np.abs(s0).max())
    assert np.allclose(d, d0, rtol=0, atol=1e-10 * np.abs(d0).max())


def test_a_cubic_is_kept_and_differentiated_exactly() -> None:
    t = np.arange(400) * 0.01
    x = np.column_stack([1 + 2 * t - t**2 + 0.5 * t**3, np.sin(0 * t), t])
    s, d = smooth_and_derivative(x, 0.01, 0.15)
    assert np.allclose(s, x, atol=1e-9)
    assert np.allclose(d[:, 0], 2 - 2 * t + 1.5 * t**2, atol=1e-8)
