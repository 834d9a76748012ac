"""A gyroscope's scale and cross-axis errors from gravity, for a sensor on a segment that
turns about a fixed point (the upper arm about the shoulder).

The magnetometer fit (:mod:`~threedarm_gui.core.gyro_self_calibration`) needs a field that
is uniform where the sensor goes; near a magnetised object it is not, and then the gyro's
few-percent errors stay and turn into degrees of heading within one arm movement. Gravity
is uniform everywhere. For a point at ``o`` (sensor axes, m) from the sensor on the same
rigid segment, the specific force there is ``f + Γ o`` with ``Γ = [ω̇]× + [ω]×²``
(``p_point = p_sensor + R o`` differentiated twice); at a point that does not move — the
shoulder — it is the gravity reaction alone, a fixed vector of the room seen in sensor
axes, so it turns with the body rate:

    s = f − c + Γ(ω) o,      ds/dt = s × ω,      ω = M w,   w = g − b,

with ``f`` the accelerometer reading, ``c`` its offset (fitted: an uncorrected
accelerometer's offset would otherwise turn with the sensor), ``M`` the gyro's correction
(``T⁻¹``) and ``b`` the still pose's gyro offset. Over a short window ``[s, e]`` of a moving
sensor (trapezoid rule on the samples)

    s(e) − s(s) = Σᵢ Δtᵢ s̄ᵢ × ω̄ᵢ,

in ``M`` (9), ``o`` (3) and ``c`` (3), fitted by Gauss-Newton over every window with
rotation. Only the rotation about axes away from the vertical is seen at any instant; as
the arm moves, every sensor axis is seen. ``M`` maps the gyro into the accelerometer's
axes, the frame the tracker fuses it with.

Frames and units: the sensor's own axes; rates rad/s, accelerations m/s², ``o`` m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.block_jackknife import block_jackknife_std
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.swing_calibration.signals import smooth_and_derivative

Array = NDArray[np.float64]

#: Smoothing of the rate before it is differentiated (s): ω̇ enters Γ.
RATE_SMOOTH_S = 0.1
#: Number of parameters: M (9, row-major), o (3), c (3).
N_PARAMS = 15


@dataclass(frozen=True)
class GravityWindows:
    """The windows of the fit: per window ``w`` (W, L + 1, 3) rates less the rest offset
    (rad/s), ``wd`` their derivatives (rad/s²), ``f`` specific forces (m/s², all raw but
    ``wd``), ``dt`` (W, L) sample intervals (s)."""

    w: Array
    wd: Array
    f: Array
    dt: Array

    def __len__(self) -> int:
        return int(self.w.shape[0])

    def take(self, idx: NDArray[np.int64]) -> GravityWindows:
        return GravityWindows(self.w[idx], self.wd[idx], self.f[idx], self.dt[idx])


def gravity_windows(
    s: SensorStream,
    t_from: float,
    t_to: float,
    bias_rad_s: Array,
    window_s: float,
    min_rate_rad_s: float,
) -> GravityWindows | None:
    """The moving windows (mean rate at least ``min_rate_rad_s``) of ``window_s`` s of ``s``
    between ``t_from`` and ``t_to`` (s) without a gap or a non-finite sample; None if none."""
    t = np.asarray(s.t, dtype=np.float64)
    i0, i1 = np.searchsorted(t, [t_from, t_to])
    if i1 - i0 < 8:
        return None
    t = t[i0:i1]
    w = np.asarray(s.gyr[i0:i1], dtype=np.float64) - np.asarray(bias_rad_s, dtype=np.float64)
    f = np.asarray(s.acc[i0:i1], dtype=np.float64)
    dt = np.diff(t)
    nominal = float(np.median(dt))
    if not nominal > 0.0:
        return None
    finite = np.all(np.isfinite(w), axis=1) & np.all(np.isfinite(f), axis=1)
    w0 = np.where(finite[:, None], w, 0.0)
    wd, near_break = rate_derivative(w, t, finite, nominal)
    n = max(2, round(window_s / nominal))
    starts = np.arange(0, len(t) - n, n)
    if starts.size == 0:
        return None
    idx = starts[:, None] + np.arange(n + 1)[None, :]
    h = dt[idx[:, :-1]]
    ok = np.all(finite[idx] & ~near_break[idx], axis=1) & np.all(h < 1.5 * nominal, axis=1)
    ok &= np.linalg.norm(w0, axis=1)[idx].mean(axis=1) >= min_rate_rad_s
    idx, h = idx[ok], h[ok]
    if idx.shape[0] == 0:
        return None
    return GravityWindows(w[idx], wd[idx], f[idx], h)


def rate_derivative(
    w: Array, t: Array, finite: NDArray[np.bool_], nominal: float
) -> tuple[Array, NDArray[np.bool_]]:
    """``ω̇`` (N, 3) of rates ``w`` (N, 3) at times ``t`` (s) on each run of regular finite
    samples (a gap of 1.5 ``nominal`` intervals or a bad sample ends a run), and which
    samples lie within half a smoothing window of a run's end (their ``ω̇`` is an edge's)."""
    dt = np.diff(t)
    w0 = np.where(finite[:, None], w, 0.0)
    wd = np.zeros_like(w0)
    brk = np.flatnonzero((dt >= 1.5 * nominal) | ~finite[1:] | ~finite[:-1]) + 1
    for lo, hi in zip(np.r_[0, brk], np.r_[brk, len(t)], strict=True):
        if hi - lo >= 7:
            wd[lo:hi] = smooth_and_derivative(w0[lo:hi], nominal, RATE_SMOOTH_S)[1]
    edge = math.ceil(RATE_SMOOTH_S / nominal / 2)
    near_break = np.zeros(len(t), dtype=bool)
    for b in np.r_[0, brk, len(t)]:
        near_break[max(0, b - edge) : b + edge] = True
    return wd, near_break


def residuals(win: GravityWindows, x: Array) -> Array:
    """``s(e) − s(s) − Σ Δt s̄ × ω̄`` (W, 3) m/s² at parameters ``x`` (15,)."""
    m = x[:9].reshape(3, 3)
    o, c = x[9:12], x[12:15]
    om = win.w @ m.T
    omd = win.wd @ m.T
    s = win.f - c + np.cross(omd, o) + np.cross(om, np.cross(om, o))
    sm = 0.5 * (s[:, 1:] + s[:, :-1])
    wm = 0.5 * (om[:, 1:] + om[:, :-1])
    integral = np.einsum("wl,wlk->wk", win.dt, np.cross(sm, wm))
    out: Array = s[:, -1] - s[:, 0] - integral
    return out


def initial_parameters(point_m: Array) -> Array:
    """``M = I``, ``o = point_m`` (3,), ``c = 0``."""
    return np.concatenate(
        [np.eye(3).reshape(9), np.asarray(point_m, dtype=np.float64), np.zeros(3)]
    )


def jacobian(win: GravityWindows, x: Array, r: Array) -> Array:
    """∂ residuals / ∂ x (R, 15) by forward differences at ``x`` (``r`` its residuals)."""
    jac = np.empty((r.size, N_PARAMS))
    for k in range(N_PARAMS):
        xp = x.copy()
        xp[k] += 1e-6
        jac[:, k] = (residuals(win, xp).reshape(-1) - r) / 1e-6
    return jac


def solve(win: GravityWindows, x0: Array, iterations: int) -> Array:
    """Gauss-Newton from ``x0`` (15,) (the model is bilinear in ``M`` and ``o`` apart from
    ``Γ``'s square, so a few steps settle it)."""
    x = np.asarray(x0, dtype=np.float64).copy()
    for _ in range(iterations):
        r = residuals(win, x).reshape(-1)
        step = np.linalg.lstsq(jacobian(win, x, r), -r, rcond=None)[0]
        x += step
        if not np.all(np.isfinite(x)):
            break
        if np.max(np.abs(step[:9])) < 1e-8:
            break
    return x


#: Most RMS of the window equations while moving, in units of their RMS at rest (noise
#: alone there): on realistic sessions with the shoulder fixed (skin, tissue, datasheet
#: errors, a dipole) it was 1.0–1.4; a shoulder that moves adds its own acceleration.
MAX_RESIDUAL_RATIO = 2.0
#: Where the fixed point may be (m from the sensor): a shoulder seen from an upper-arm sensor
#: (humerus 0.2–0.4 m, the sensor 2–5 cm above the elbow, a few cm off the bone).
POINT_RANGE_M = (0.1, 0.6)


@dataclass(frozen=True)
class GravityFit:
    """``matrix`` ``M`` (3, 3) with jackknife standard errors ``std`` (3, 3), the fixed
    ``point_m`` (3,) and accelerometer ``offset_m_s2`` (3,) in sensor axes, ``windows``
    used, ``residual_rms_m_s2`` of the window equations while moving and ``noise_rms_m_s2``
    at rest; ``reason`` non-empty when the fit is not to be used."""

    matrix: Array
    std: Array
    point_m: Array
    offset_m_s2: Array
    windows: int
    residual_rms_m_s2: float
    noise_rms_m_s2: float = math.nan
    reason: str = ""


def fit_from_gravity(
    stream: SensorStream,
    bias_rad_s: Array,
    t_rest: tuple[float, float],
    t_from: float,
    t_to: float,
    *,
    window_s: float,
    min_rate_rad_s: float,
    min_windows: int,
    blocks: int,
    iterations: int,
) -> GravityFit:
    """Fit ``M``, the fixed point and the accelerometer offset of one sensor from its
    samples in ``[t_from, t_to)`` (s). ``t_rest``: a span (s) of the still pose, arm down:
    its windows give the equations' noise, and its specific force points from the sensor
    towards the shoulder (the fit starts with the point 0.25 m that way)."""
    nan3 = np.full((3, 3), np.nan)
    win = gravity_windows(stream, t_from, t_to, bias_rad_s, window_s, min_rate_rad_s)
    still = gravity_windows(stream, t_rest[0], t_rest[1], bias_rad_s, window_s, 0.0)
    n = 0 if win is None else len(win)
    t = np.asarray(stream.t)
    acc = np.asarray(stream.acc)[(t >= t_rest[0]) & (t < t_rest[1])]
    acc = acc[np.all(np.isfinite(acc), axis=1)]
    up = acc.mean(axis=0) if len(acc) else np.zeros(3)

    def refused(reason: str) -> GravityFit:
        return GravityFit(np.eye(3), nan3, np.zeros(3), np.zeros(3), n, math.nan, reason=reason)

    if still is None or not np.linalg.norm(up) > 0.0:
        return refused("no still pose to measure the noise")
    if win is None or n < min_windows:
        return refused(f"too little rotation: {n} windows (need {min_windows})")
    x0 = initial_parameters(0.25 * up / np.linalg.norm(up))
    x = solve(win, x0, iterations)
    if not np.all(np.isfinite(x)):
        return refused("the fit did not converge")
    r = residuals(win, x).reshape(-1)
    std = block_jackknife_std(jacobian(win, x, r), r, n, blocks)[:9].reshape(3, 3)
    rms = float(np.sqrt(np.mean(r**2)))
    noise = float(np.sqrt(np.mean(residuals(still, x) ** 2)))
    point = x[9:12]
    reason = ""
    dist = float(np.linalg.norm(point))
    if not rms <= MAX_RESIDUAL_RATIO * noise:
        reason = (
            f"the shoulder did not stay put: the rotation against gravity fits to "
            f"{rms:.3f} m/s² RMS, noise alone gives {noise:.3f}"
        )
    elif not POINT_RANGE_M[0] <= dist <= POINT_RANGE_M[1]:
        reason = (
            f"the point the sensor turned about is {dist:.2f} m away, not where a shoulder "
            f"can be ({POINT_RANGE_M[0]:g}–{POINT_RANGE_M[1]:g} m)"
        )
    return GravityFit(x[:9].reshape(3, 3), std, point, x[12:15], n, rms, noise, reason)
