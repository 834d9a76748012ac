"""Smooth scalar angle trajectories with exact first and second time derivatives.

Every trajectory is a callable ``fn(t) -> (θ, θ', θ'')`` on times ``t`` (N,) in s, giving
the angle in rad, its rate in rad/s and its acceleration in rad/s², each (N,). They are
pure functions of time (no state), so a simulation can be evaluated in any chunks and
for unbounded durations. Derivatives are analytic: the simulator's gyroscope and
accelerometer are computed from them, never by finite differences.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
AngleTriple = tuple[Array, Array, Array]


class AngleFn:
    """Base class: ``__call__(t)`` returns ``(θ rad, θ' rad/s, θ'' rad/s²)``, each (N,)."""

    def __call__(self, t: Array) -> AngleTriple:
        raise NotImplementedError

    def __add__(self, other: AngleFn) -> AngleFn:
        return Sum((self, other))


@dataclass(frozen=True)
class Constant(AngleFn):
    """A fixed angle ``value_rad``."""

    value_rad: float = 0.0

    def __call__(self, t: Array) -> AngleTriple:
        z = np.zeros_like(t, dtype=np.float64)
        return z + self.value_rad, z, z.copy()


def min_jerk_profile(tau: Array) -> AngleTriple:
    """Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivatives ds/dτ, d²s/dτ².

    ``tau`` is clipped to [0, 1]; velocity and acceleration vanish at both ends (C2 joins).
    """
    x = np.clip(tau, 0.0, 1.0)
    s = x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


@dataclass(frozen=True)
class MinJerkPath(AngleFn):
    """Point-to-point minimum-jerk moves through knots ``(time s, angle rad)``.

    Between consecutive knots the angle follows a quintic minimum-jerk blend; it rests at
    each knot (zero rate and acceleration), so the path is C2. Before the first knot and
    after the last the angle is constant. Two knots at the same time make an instant jump
    of the *parametrisation*; only use that where the arm is at rest and the physical
    orientation is the same on both sides (see ``movements.test3``).
    """

    times_s: tuple[float, ...]
    values_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.times_s) != len(self.values_rad) or not self.times_s:
            raise ValueError("MinJerkPath needs as many knot times as values, at least one")
        if np.any(np.diff(self.times_s) < 0):
            raise ValueError("MinJerkPath knot times must not decrease")

    def __call__(self, t: Array) -> AngleTriple:
        tk = np.asarray(self.times_s, dtype=np.float64)
        vk = np.asarray(self.values_rad, dtype=np.float64)
        # Segment i runs from knot i to knot i+1; side="right" makes a jump take effect at
        # the knot time itself.
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, max(len(tk) - 2, 0))
        if len(tk) == 1:
            z = np.zeros_like(t, dtype=np.float64)
            return z + vk[0], z, z.copy()
        t0, t1 = tk[i], tk[i + 1]
        v0, v1 = vk[i], vk[i + 1]
        dur = t1 - t0
        safe = np.where(dur > 0, dur, 1.0)
        tau = np.where(dur > 0, (t - t0) / safe, 1.0)
        s, ds, dds = min_jerk_profile(tau)
        dv = v1 - v0
        before = t < tk[0]
        theta = np.where(before, vk[0], v0 + dv * s)
        rate = np.where((dur > 0) & ~before, dv * ds / safe, 0.0)
        acc = np.where((dur > 0) & ~before, dv * dds / safe**2, 0.0)
        return theta, rate, acc


@dataclass(frozen=True)
class SumOfSines(AngleFn):
    """Σ Aᵢ sin(2π fᵢ t + φᵢ): a band-limited, seeded, unbounded-duration signal (rad)."""

    amplitudes_rad: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases_rad: tuple[float, ...]

    def __call__(self, t: Array) -> AngleTriple:
        a = np.asarray(self.amplitudes_rad)[:, None]
        w = 2.0 * np.pi * np.asarray(self.frequencies_hz)[:, None]
        arg = w * t[None, :] + np.asarray(self.phases_rad)[:, None]
        s, c = np.sin(arg), np.cos(arg)
        return (
            np.sum(a * s, axis=0),
            np.sum(a * w * c, axis=0),
            np.sum(-a * w * w * s, axis=0),
        )

    @staticmethod
    def random(
        rng: np.random.Generator,
        rms_rad: float,
        f_low_hz: float,
        f_high_hz: float,
        n: int = 6,
    ) -> SumOfSines:
        """``n`` sines with log-uniform frequencies in [f_low, f_high], total rms ``rms_rad``."""
        f = np.exp(rng.uniform(np.log(f_low_hz), np.log(f_high_hz), n))
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        raw = rng.uniform(0.5, 1.0, n)
        # rms of Σ Aᵢ sin(…) with incommensurate frequencies is sqrt(Σ Aᵢ²/2).
        amp = raw * rms_rad / np.sqrt(np.sum(raw**2) / 2.0)
        return SumOfSines(tuple(amp.tolist()), tuple(f.tolist()), tuple(phi.tolist()))


@dataclass(frozen=True)
class Squashed(AngleFn):
    """``centre + half_range · sin(inner(t))``: always within [centre ± half_range]."""

    centre_rad: float
    half_range_rad: float
    inner: AngleFn

    def __call__(self, t: Array) -> AngleTriple:
        u, du, ddu = self.inner(t)
        s, c = np.sin(u), np.cos(u)
        h = self.half_range_rad
        return self.centre_rad + h * s, h * c * du, h * (c * ddu - s * du * du)


@dataclass(frozen=True)
class Sum(AngleFn):
    """Sum of several trajectories."""

    parts: tuple[AngleFn, ...]

    def __call__(self, t: Array) -> AngleTriple:
        th = np.zeros_like(t, dtype=np.float64)
        rate, acc = th.copy(), th.copy()
        for p in self.parts:
            a, b, c = p(t)
            th, rate, acc = th + a, rate + b, acc + c
        return th, rate, acc


@dataclass(frozen=True)
class Scaled(AngleFn):
    """``weight(t) · fn(t)`` (product rule); e.g. a smooth ramp fading ``fn`` in."""

    weight: AngleFn
    fn: AngleFn

    def __call__(self, t: Array) -> AngleTriple:
        w, dw, ddw = self.weight(t)
        if not (np.any(w) or np.any(dw) or np.any(ddw)):
            # Faded out over this whole chunk: skip evaluating ``fn`` (a large saving for
            # long free-movement sessions whose sway is off after the first seconds).
            z = np.zeros_like(w)
            return z, z.copy(), z.copy()
        f, df, ddf = self.fn(t)
        return w * f, dw * f + w * df, ddw * f + 2.0 * dw * df + w * ddf


def ramp(t_start_s: float, duration_s: float) -> MinJerkPath:
    """A weight rising smoothly from 0 (before ``t_start_s``) to 1 (after ``+duration_s``)."""
    return MinJerkPath((t_start_s, t_start_s + duration_s), (0.0, 1.0))


def knots_deg(points: Sequence[tuple[float, float]]) -> MinJerkPath:
    """A ``MinJerkPath`` from ``(time s, angle deg)`` pairs."""
    return MinJerkPath(
        tuple(float(p[0]) for p in points), tuple(float(np.radians(p[1])) for p in points)
    )
