"""Signal pre-processing of thesis 3.3: low-pass filter and normalisation, corrected.

The thesis's normalisation (3.1–3.4) divides by the squared norm; here vectors are divided by
their Euclidean norm and zero or non-finite vectors are refused.
The low-pass is the thesis's first-order Butterworth (1 Hz at the sample rate). It keeps
gravity but delays the measurement (group delay ≈ 1/(2π f_c) ≈ 0.16 s at 1 Hz), so the
tracking pipeline uses it only when asked (``TrackerParams.lowpass_hz``); the accuracy
benchmark measures the effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def normalize_vectors(v: ArrayLike) -> Array:
    """Unit vectors ``v / |v|`` over the last axis; ``ValueError`` on zero or non-finite."""
    a = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n == 0.0):
        raise ValueError("cannot normalise a zero or non-finite vector")
    out: Array = a / n
    return out


@dataclass(frozen=True, slots=True)
class FirstOrderLowPass:
    """Coefficients of a first-order Butterworth low-pass, bilinear transform with prewarping.

    ``y[n] = b0·x[n] + b1·x[n-1] − a1·y[n-1]``; identical to ``scipy.signal.butter(1, …)``.
    """

    b0: float
    b1: float
    a1: float

    @staticmethod
    def design(cutoff_hz: float, rate_hz: float) -> FirstOrderLowPass:
        if not 0.0 < cutoff_hz < rate_hz / 2.0:
            raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {rate_hz / 2} Hz)")
        k = math.tan(math.pi * cutoff_hz / rate_hz)
        b0 = k / (1.0 + k)
        return FirstOrderLowPass(b0, b0, (k - 1.0) / (1.0 + k))

    def apply(self, x: ArrayLike) -> Array:
        """Filter (N, ...) along axis 0, starting from rest at the first sample (batch)."""
        a = np.asarray(x, dtype=np.float64)
        y = np.empty_like(a)
        prev_x = a[0]
        prev_y = a[0]
        for i in range(a.shape[0]):
            prev_y = self.b0 * a[i] + self.b1 * prev_x - self.a1 * prev_y
            prev_x = a[i]
            y[i] = prev_y
        return y
