"""A shoulder that moves: smooth random translation of the shoulder joint in GB.

The arm model's shoulder is a fixed pivot at the GB origin; real shoulders move with the
trunk (sway, leaning, shrugging). This adds a translation ``s(t)`` of the whole arm, as a
sum of sinusoids per GB axis, so each sensor also feels ``s̈(t)``. Orientations do not
change (GB stays the trunk's frame), and the truth keeps elbow and wrist relative to the
shoulder, which is what the trackers estimate. The movement fades in over
``RAMP_S`` from ``start_s`` (by default the end of the still pose, when the person is asked
to stand still) with a quintic smoothstep, so position, velocity and acceleration stay
continuous.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

SHOULDER_STREAM = 9  # the seed_rng key of the shoulder's random stream
N_TERMS = 4  # sinusoids per axis
FREQ_RANGE_HZ = (0.1, 1.0)  # trunk and shoulder-girdle movement during arm tasks
RAMP_S = 2.0


@dataclass(frozen=True)
class ShoulderTranslation:
    """``s(t) = e(t) Σ_k a_k sin(2π f_k t + φ_k)`` per GB axis; arrays (3, K): m, Hz, rad;
    ``e`` rises smoothly from 0 at ``start_s`` to 1 at ``start_s + RAMP_S``."""

    amplitude_m: Array
    frequency_hz: Array
    phase_rad: Array
    start_s: float = 0.0

    @classmethod
    def random(
        cls, rms_m: float, rng: np.random.Generator, start_s: float = 0.0
    ) -> ShoulderTranslation:
        """Per axis ``rms_m`` (m) rms displacement, frequencies uniform in the range."""
        freq = rng.uniform(*FREQ_RANGE_HZ, size=(3, N_TERMS))
        phase = rng.uniform(0.0, 2.0 * np.pi, size=(3, N_TERMS))
        weights = rng.uniform(0.5, 1.0, size=(3, N_TERMS))
        # The rms of Σ a_k sin(·) with distinct frequencies is sqrt(Σ a_k² / 2).
        scale = rms_m / np.sqrt(0.5 * np.sum(weights**2, axis=1, keepdims=True))
        return cls(weights * scale, freq, phase, start_s)

    def _envelope(self, tt: Array) -> tuple[Array, Array, Array]:
        """e, ė, ë (N,) of the quintic smoothstep 10x³ − 15x⁴ + 6x⁵, x = (t − start) / ramp."""
        x = np.clip((tt - self.start_s) / RAMP_S, 0.0, 1.0)
        e = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
        de = 30.0 * x**2 * (1.0 - x) ** 2 / RAMP_S
        dde = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / RAMP_S**2
        return e, de, dde

    def _waves(self, tt: Array) -> tuple[Array, Array, Array]:
        """u, u̇, ü (N, 3): the sum of sinusoids and its derivatives."""
        w = 2.0 * np.pi * self.frequency_hz  # (3, K)
        arg = tt[:, None, None] * w[None] + self.phase_rad[None]  # (N, 3, K)
        a = self.amplitude_m[None]
        u = np.sum(a * np.sin(arg), axis=-1)
        du = np.sum(a * w[None] * np.cos(arg), axis=-1)
        ddu = np.sum(-a * (w**2)[None] * np.sin(arg), axis=-1)
        return u, du, ddu

    def position(self, t: ArrayLike) -> Array:
        """Shoulder position (N, 3) m in GB at times ``t`` (N,) s."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        e, _, _ = self._envelope(tt)
        u, _, _ = self._waves(tt)
        return e[:, None] * u

    def acceleration(self, t: ArrayLike) -> Array:
        """Shoulder acceleration (N, 3) m/s² in GB (exact: ë u + 2 ė u̇ + e ü)."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        e, de, dde = self._envelope(tt)
        u, du, ddu = self._waves(tt)
        return dde[:, None] * u + 2.0 * de[:, None] * du + e[:, None] * ddu
