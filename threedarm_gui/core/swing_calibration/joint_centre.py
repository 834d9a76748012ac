"""Where the joints are relative to the sensors, and the two sensors' relative clock.

Sensors sit on the skin, a few cm from the joints and off the bone axis, so the swing's
lever arms (shoulder → sensor) are not the segment lengths.

**Elbow centre** (joint position estimation from two IMUs, after Seel et al. 2012): the
elbow centre is a point of both segments, so the specific force there, computed from
either sensor, has the same magnitude at every instant:

    |f_U + Γ_U·o_U| = |f_L + Γ_L·o_L|,    Γ = [ω̇]× + [ω]×²,

with ``o_U`` / ``o_L`` the vectors from each sensor to the elbow centre in its own axes
(``p_joint = p_sensor + R·o`` ⇒ ``p̈_joint = p̈_sensor + R(ω̇×o + ω×(ω×o))``). Magnitudes do
not depend on the two sensors' relative orientation, so gyro drift does not enter. Each
accelerometer's bias (up to ±0.6 m/s² per axis, which would change the magnitudes) is
estimated with them (``f − b``; the gravity direction turns in the sensor frames as the arm
moves, which makes it observable), with a prior of that size. Solved by robust nonlinear
least squares over the elbow motion after the swing. The elbow's two
axes (flexion, pronation) meet at the centre, so flexion with some pronation fixes it.

**Relative clock**: during the swing the arm is one rigid body, so both gyroscopes read
the same |ω|; the lag that best aligns the two |ω| curves is the lower sensor's time-stamp
offset behind the upper's (BLE links stamp each sensor with its own latency).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.samples import LOWER, UPPER
from threedarm_gui.core.swing_calibration.signals import CommonGrid, smooth_and_derivative

Array = NDArray[np.float64]

#: Largest inter-sensor time-stamp offset looked for (s).
MAX_CLOCK_OFFSET_S = 0.15
#: Samples with both |ω| below this (rad/s) carry nothing about the joint centre.
MIN_RATE_RAD_S = 0.3
#: At most this many samples enter the joint-centre fit (evenly spread).
MAX_FIT_SAMPLES = 4000
#: Scale of the weak prior on each accelerometer bias (m/s², the MPU-9250's zero-g range;
#: one residual row per bias, against thousands of samples).
ACC_BIAS_PRIOR_M_S2 = 0.6
#: The same for each accelerometer axis's scale error (±3 %).
ACC_SCALE_PRIOR = 0.03


@dataclass(frozen=True)
class ClockOffset:
    """The lower sensor's time-stamp lag behind the upper's from the swing.

    ``offset_s``: the lag (s; 0 when the swing is too short to tell); ``std_s``: its
    standard error (s) from the misfit left at that lag, counting the misfit's correlation
    over time (soft tissue and sensor errors are slow, not white); ``correlation``: the
    normalised correlation of the two |ω| curves at that lag (1: same shape); ``interior``:
    the best lag lies inside the searched ±``MAX_CLOCK_OFFSET_S`` (at its edge the true lag
    may be further out). NaN when not estimated.
    """

    offset_s: float
    std_s: float
    correlation: float
    interior: bool


def sensor_time_offset(grid: CommonGrid, rows: slice, bias: dict[str, Array]) -> ClockOffset:
    """Lag τ (s) of the lower sensor's time stamps behind the upper's over grid ``rows``
    (the swing): the τ minimising the mean of (|ω_L(t + τ)| − c·|ω_U(t)|)² (best gain c)
    over rows where neither sensor is in a gap, to a fraction of a sample (parabola through
    the best three lags)."""
    none = ClockOffset(0.0, math.nan, math.nan, False)
    w_u = np.linalg.norm(grid.gyr[UPPER] - bias[UPPER], axis=1)
    w_l = np.linalg.norm(grid.gyr[LOWER] - bias[LOWER], axis=1)
    ok = grid.usable(slice(0, len(w_u)))
    k_max = max(1, round(MAX_CLOCK_OFFSET_S / grid.dt))
    a = max(rows.start, k_max)
    b = min(rows.stop, len(w_u) - k_max)
    if b - a < 4 * k_max:
        return none
    lags = np.arange(-k_max, k_max + 1)
    ref, ok_ref = w_u[a:b], ok[a:b]

    def fit(k: int) -> tuple[float, float, float]:
        """(mean squared misfit, best gain c, correlation) at lag k (grid steps)."""
        m = ok_ref & ok[a + k : b + k]
        x, y = ref[m], w_l[a + k : b + k][m]
        xx, yy, xy = float(x @ x), float(y @ y), float(x @ y)
        if m.sum() < 4 * k_max or xx <= 0.0 or yy <= 0.0:
            return math.inf, math.nan, math.nan
        return (yy - xy * xy / xx) / m.sum(), xy / xx, xy / math.sqrt(xx * yy)

    fits = [fit(int(k)) for k in lags]
    cost = np.array([f[0] for f in fits])
    i = int(np.argmin(cost))
    if not math.isfinite(cost[i]):
        return none
    frac = 0.0
    interior = 0 < i < len(lags) - 1 and bool(np.isfinite(cost[i - 1 : i + 2]).all())
    if interior:
        c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
        den = c0 - 2.0 * c1 + c2
        frac = 0.5 * (c0 - c2) / den if den > 0 else 0.0
    k = int(lags[i])
    m = ok_ref & ok[a + k : b + k]
    y = w_l[a + k : b + k]
    e = (y - fits[i][1] * ref)[m]
    g = np.gradient(y)[m] / grid.dt  # d|ω_L|/dt, rad/s²
    return ClockOffset(
        float((lags[i] + frac) * grid.dt),
        _lag_std_s(e, g),
        fits[i][2],
        interior,
    )


def _lag_std_s(e: Array, g: Array) -> float:
    """Standard error of a lag fitted by least squares, in the time unit of ``g``: residuals
    ``e`` (N,), slope of the shifted signal ``g`` (N,) per that unit; √Var(Σ g·e) / Σ g²,
    with Var(Σ g·e) = Σ_k C_e(k)·Σ_i g_i·g_(i+k) over the residuals' autocovariance C_e up
    to its first non-positive lag."""
    gg = float(g @ g)
    n = len(e)
    if gg <= 0.0 or n < 8:
        return math.nan
    var = float(e @ e) / n * gg
    for k in range(1, n // 4):
        c_k = float(e[k:] @ e[:-k]) / n
        if c_k <= 0.0:
            break
        var += 2.0 * c_k * float(g[k:] @ g[:-k])
    return math.sqrt(var) / gg if var > 0.0 else math.nan


@dataclass(frozen=True)
class JointCentreFit:
    """The elbow centre seen from each sensor (m, in that sensor's axes).

    ``o_upper_m`` (3,) upper sensor → elbow centre; ``o_lower_m`` (3,) lower sensor → elbow
    centre; ``std_upper_m`` / ``std_lower_m`` (3,) their standard errors;
    ``residual_rms_m_s2`` RMS of the magnitude mismatch; ``signal_rms_m_s2`` RMS of
    |Γ_U·o_U| (how much the motion excited the centre); ``n`` samples used.
    """

    o_upper_m: Array
    o_lower_m: Array
    std_upper_m: Array
    std_lower_m: Array
    residual_rms_m_s2: float
    signal_rms_m_s2: float
    n: int


def _away_from_gaps(grid: CommonGrid, rows: slice, smooth_s: float) -> NDArray[np.bool_]:
    """Rows of ``rows`` at least one smoothing window away from any gap."""
    ok = grid.usable(rows)
    n = max(1, round(smooth_s / grid.dt))
    bad = np.convolve((~ok).astype(np.float64), np.ones(2 * n + 1), mode="same") > 0
    out: NDArray[np.bool_] = ~bad
    return out


def _gamma(omega: Array, omega_dot: Array) -> Array:
    """Γ (N, 3, 3) = [ω̇]× + [ω]×²."""
    z = np.zeros(len(omega))

    def sk(v: Array) -> Array:
        x, y, w = v[:, 0], v[:, 1], v[:, 2]
        out: Array = np.stack(
            [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
        )
        return out

    s = sk(omega)
    out: Array = sk(omega_dot) + s @ s
    return out


def fit_elbow_centre(
    grid: CommonGrid,
    rows: slice,
    bias: dict[str, Array],
    *,
    smooth_s: float = 0.1,
) -> JointCentreFit | None:
    """Elbow centre from the motion in grid ``rows`` (see module doc); None when fewer
    than 200 samples move."""
    f, g = {}, {}
    for s in (UPPER, LOWER):
        omega, omega_dot = smooth_and_derivative(grid.gyr[s][rows] - bias[s], grid.dt, smooth_s)
        acc, _ = smooth_and_derivative(grid.acc[s][rows], grid.dt, smooth_s)
        f[s], g[s] = acc, _gamma(omega, omega_dot)
        if s == UPPER:
            moving = np.linalg.norm(omega, axis=1) > MIN_RATE_RAD_S
        else:
            moving |= np.linalg.norm(omega, axis=1) > MIN_RATE_RAD_S
    idx = np.flatnonzero(moving & _away_from_gaps(grid, rows, smooth_s))
    if len(idx) < 200:
        return None
    if len(idx) > MAX_FIT_SAMPLES:
        idx = idx[np.linspace(0, len(idx) - 1, MAX_FIT_SAMPLES).astype(np.int64)]
    fu, fl = f[UPPER][idx], f[LOWER][idx]
    gu, gl = g[UPPER][idx], g[LOWER][idx]

    n = len(idx)

    # Unknowns x = (o_U, o_L, b_U, b_L): centres (m) and accelerometer biases (m/s²).
    def parts(x: Array) -> tuple[Array, Array]:
        return fu - x[6:9] + gu @ x[:3], fl - x[9:12] + gl @ x[3:6]

    def resid(x: Array) -> Array:
        a, b = parts(x)
        e = np.linalg.norm(a, axis=1) - np.linalg.norm(b, axis=1)
        out: Array = np.concatenate([e, x[6:] / ACC_BIAS_PRIOR_M_S2])
        return out

    def jac(x: Array) -> Array:
        a, b = parts(x)
        ua = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-9)
        ub = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-9)
        top = np.hstack(
            [np.einsum("ni,nij->nj", ua, gu), -np.einsum("ni,nij->nj", ub, gl), -ua, ub]
        )
        prior = np.hstack([np.zeros((6, 6)), np.eye(6) / ACC_BIAS_PRIOR_M_S2])
        out: Array = np.vstack([top, prior])
        return out

    x_scale = np.array([0.05] * 6 + [0.3] * 6)
    from scipy.optimize import least_squares  # imported here: it is slow to import

    sol = least_squares(resid, np.zeros(12), jac=jac, loss="soft_l1", f_scale=0.3, x_scale=x_scale)
    x = sol.x
    e = resid(x)[:n]
    j = jac(x)[:n]
    # Smoothing correlates neighbouring residuals: count one independent sample per window.
    n_window = max(1, round(smooth_s / grid.dt))
    sigma2 = n_window * float(np.mean(e**2)) * len(e) / max(len(e) - 6, 1)
    try:
        cov = sigma2 * np.linalg.inv(j.T @ j)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std = np.full(12, math.inf)
    signal = float(np.sqrt(np.mean(np.sum((gu @ x[:3]) ** 2, axis=1))))
    return JointCentreFit(
        o_upper_m=x[:3].copy(),
        o_lower_m=x[3:6].copy(),
        std_upper_m=std[:3],
        std_lower_m=std[3:6],
        residual_rms_m_s2=float(np.sqrt(np.mean(e**2))),
        signal_rms_m_s2=signal,
        n=len(e),
    )


@dataclass(frozen=True)
class FixedPointFit:
    """A point fixed in the room (the shoulder) seen from one sensor on a segment turning
    about it: ``o_m`` (3,) sensor → point in sensor axes, ``std_m`` (3,) its standard
    errors, ``gravity_m_s2`` and ``acc_bias_m_s2`` (3,) what the accelerometer was found to
    read, ``residual_rms_m_s2`` and ``n`` samples."""

    o_m: Array
    std_m: Array
    gravity_m_s2: float
    acc_bias_m_s2: Array
    residual_rms_m_s2: float
    n: int


def fit_fixed_point(
    grid: CommonGrid,
    sensor: str,
    rows: slice,
    bias: Array,
    gravity_m_s2: float,
    *,
    smooth_s: float = 0.1,
) -> FixedPointFit | None:
    """The point of the segment that stays put, from one sensor: there the specific force
    is the gravity reaction alone, so ``|(1 + k)∘(f − b) + Γ·o| = g`` at every instant (the
    one-sensor form of the joint-position constraint). Unknowns: o, the accelerometer's bias
    b and per-axis scale error k (weak priors of the MPU-9250's ranges); g is the still
    pose's ``gravity_m_s2`` (it fixes the scale). None when fewer than 200 samples move."""
    omega, omega_dot = smooth_and_derivative(grid.gyr[sensor][rows] - bias, grid.dt, smooth_s)
    acc, _ = smooth_and_derivative(grid.acc[sensor][rows], grid.dt, smooth_s)
    gam = _gamma(omega, omega_dot)
    ok = _away_from_gaps(grid, rows, smooth_s)
    moving = (np.linalg.norm(omega, axis=1) > MIN_RATE_RAD_S) & ok
    if np.count_nonzero(moving) < 200:
        return None
    idx = np.flatnonzero(ok)
    if len(idx) > MAX_FIT_SAMPLES:
        idx = idx[np.linspace(0, len(idx) - 1, MAX_FIT_SAMPLES).astype(np.int64)]
    f, g = acc[idx], gam[idx]
    n = len(idx)
    prior = np.array([ACC_BIAS_PRIOR_M_S2] * 3 + [ACC_SCALE_PRIOR] * 3)

    # x = (o (3), b (3), k (3), g)
    def vec(x: Array) -> Array:
        out: Array = (1.0 + x[6:9]) * (f - x[3:6]) + g @ x[:3]
        return out

    def resid(x: Array) -> Array:
        e = np.linalg.norm(vec(x), axis=1) - gravity_m_s2
        out: Array = np.concatenate([e, x[3:9] / prior])
        return out

    def jac(x: Array) -> Array:
        v = vec(x)
        u = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
        top = np.hstack([np.einsum("ni,nij->nj", u, g), -u * (1.0 + x[6:9]), u * (f - x[3:6])])
        rows_prior = np.hstack([np.zeros((6, 3)), np.diag(1.0 / prior)])
        out: Array = np.vstack([top, rows_prior])
        return out

    x0 = np.zeros(9)
    x_scale = np.array([0.1] * 3 + [0.3] * 3 + [0.03] * 3)
    from scipy.optimize import least_squares  # imported here: it is slow to import

    sol = least_squares(resid, x0, jac=jac, loss="soft_l1", f_scale=0.3, x_scale=x_scale)
    x = sol.x
    e = resid(x)[:n]
    j = jac(x)[:n]
    # Smoothing correlates neighbouring residuals: one independent sample per window.
    per_window = max(1, round(smooth_s / grid.dt) * n // max(rows.stop - rows.start, 1))
    sigma2 = per_window * float(np.mean(e**2)) * n / max(n - 9, 1)
    try:
        std = np.sqrt(np.maximum(np.diag(sigma2 * np.linalg.pinv(j.T @ j)), 0.0))[:3]
    except np.linalg.LinAlgError:
        std = np.full(3, math.inf)
    return FixedPointFit(
        o_m=x[:3].copy(),
        std_m=std,
        gravity_m_s2=gravity_m_s2,
        acc_bias_m_s2=x[3:6].copy(),
        residual_rms_m_s2=float(np.sqrt(np.mean(e**2))),
        n=n,
    )
