"""Accelerometer offsets, scale and cross-axis errors, found from a session's arm motion.

A MEMS accelerometer reads ``a = T f + b`` with an offset ``b`` (MPU-9250: up to ±0.6 m/s²)
and a scale and cross-axis matrix ``T`` a few percent from the identity. The still pose
cannot tell ``b`` from a tilt (3.5° for 0.6 m/s²), and as the sensor turns the offset turns
with it: centimetres at the wrist. The arm itself is the reference. With ``A = T⁻¹`` the
specific force is ``f = A (a − b)`` and, for a point at ``o`` from the sensor (sensor axes)
on the same rigid segment, ``f + Γ o`` with ``Γ = [ω̇]× + [ω]×²`` (``p_point = p_sensor +
R o``, differentiated twice). Then, at every instant:

* **shoulder** (a point the upper arm turns about, fixed in the room): its specific force is
  the gravity reaction alone, ``|f_U + Γ_U o_S| = g``;
* **elbow** (a point of both segments): its specific force is one vector seen in two sets
  of axes, so ``|f_U + Γ_U o_E| = |f_L + Γ_L o_L|`` (Seel et al. 2012);
* **field** (when it is uniform where the sensors went): the angle between that vector and
  the Earth's field does not change with the axes, so, with ``n = (m − h)/|m − h|`` the
  hard-iron corrected field direction, ``(f_U + Γ_U o_S) · n_U = K`` (the field's vertical
  part, constant) and ``(f_U + Γ_U o_E) · n_U = (f_L + Γ_L o_L) · n_L``; and
  ``|m − h| = F`` gives ``h``.

All parameters — ``A`` (9 each, or its symmetric part without the field, where a turn of
the axes is not observable), ``b``, the points ``o_S``, ``o_E``, ``o_L``, ``h``, ``F``,
``K`` — are fitted together by robust nonlinear least squares over the first ``FIT_S`` s
(at most ``MAX_SAMPLES`` samples, spread evenly). ``g`` is ``GRAVITY_M_S2``: the local
value differs by up to 0.2 %, which only scales every corrected reading alike.

Applied only when the data says so (each sensor on its own): the correction is significant
(χ² of ``(A − I, b)`` against their standard errors, from the fit's Jacobian with the
residuals' correlation over the smoothing window counted, plus ``MODEL_ERROR``, at least the
1 % point of χ² with 12 degrees of freedom), plausible (``|b|`` and ``|A − I|`` within
``max_bias_m_s2`` / ``max_deviation``), and the model fits (the shoulder-norm residual's RMS
at most ``max_residual_m_s2``). The gyro rates enter only through ``Γ``; their rest offset
is the steadiest second's mean.

Frames and units: each sensor's own axes; accelerations m/s², rates rad/s, fields µT, s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.live_fit_buffer import LiveFitBuffer, LiveSelfCalibration
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.screening import bad_samples
from threedarm_gui.core.still_pose import heading_and_tilt
from threedarm_gui.core.swing_calibration.joint_centre import _gamma
from threedarm_gui.core.swing_calibration.phases import rest_gyro_bias
from threedarm_gui.core.swing_calibration.signals import (
    CalibrationError,
    moving_average,
    resample_streams,
    smooth_and_derivative,
)

Array = NDArray[np.float64]

SENSORS = (UPPER, LOWER)
#: Seconds from the start of the recording the fit looks at.
FIT_S = 300.0
#: At most this many samples enter the fit (evenly spread over the fit's span).
MAX_SAMPLES = 3000
#: Smoothing (s) of the readings and of ω̇ (Savitzky–Golay, one window for all).
SMOOTH_S = 0.1
#: Gravity the shoulder's specific force is scaled to (m/s²).
GRAVITY_M_S2 = 9.81
#: The 1 % point of χ² with 12 degrees of freedom.
CHI2_12_P01 = 26.217
#: Error of the model the Jacobian's standard errors cannot see (bias m/s², matrix
#: fraction): soft tissue, the interpolation onto one grid, the smoothing's lag.
MODEL_ERROR_BIAS_M_S2 = 0.01
MODEL_ERROR = 0.002
#: Least rotation (s with |ω| above MIN_RATE_RAD_S on either sensor) the fit needs.
MIN_MOVING_S = 5.0
MIN_RATE_RAD_S = 0.3
#: Weak priors (one row per parameter, against thousands of samples): the datasheet ranges.
BIAS_PRIOR_M_S2 = 0.6
MATRIX_PRIOR = 0.03
#: Weight of the field-norm rows (µT → the m/s² of the other rows).
FIELD_WEIGHT = 0.2

# Parameter layout of the joint fit.
_EU, _BU, _OS, _HU, _FU, _K = slice(0, 9), slice(9, 12), slice(12, 15), slice(15, 18), 18, 19
_EL, _BL, _OE, _OL, _HL, _FL = (
    slice(20, 29), slice(29, 32), slice(32, 35), slice(35, 38), slice(38, 41), 41,
)  # fmt: skip
_N = 42


@dataclass(frozen=True)
class AccelScaleLimits:
    """Checks of the module doc: ``min_chi2``, ``max_bias_m_s2``, ``max_deviation``,
    ``max_residual_m_s2``; ``max_norm_ratio``: the field is uniform when the spread of
    ``|m − h|`` is at most this times the still pose's magnetometer noise."""

    min_chi2: float = CHI2_12_P01
    max_bias_m_s2: float = 1.5
    max_deviation: float = 0.10
    #: On realistic sessions with a fixed shoulder (held-out seeds) the shoulder rows'
    #: RMS stayed within 0.05 m/s²; a shoulder translating 2 cm rms gives 0.36–0.43.
    max_residual_m_s2: float = 0.15
    max_norm_ratio: float = 1.5


@dataclass
class AccelFit:
    """One sensor's result: ``matrix`` ``A`` (3, 3) and ``bias_m_s2`` ``b`` (3,) with
    ``f = A (a − b)``, their standard errors, ``chi2``, ``applied`` and, when not,
    ``reason``."""

    matrix: Array = field(default_factory=lambda: np.eye(3))
    bias_m_s2: Array = field(default_factory=lambda: np.zeros(3))
    matrix_std: Array = field(default_factory=lambda: np.full((3, 3), np.nan))
    bias_std_m_s2: Array = field(default_factory=lambda: np.full(3, np.nan))
    chi2: float = float("nan")
    applied: bool = False
    reason: str = ""

    def apply(self, s: SensorStream) -> SensorStream:
        """``s`` with the accelerometer corrected (others unchanged)."""
        acc = (np.asarray(s.acc, dtype=np.float64) - self.bias_m_s2) @ self.matrix.T
        return SensorStream(s.t, acc, s.gyr, s.mag, dict(s.extra))

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "applied": self.applied,
            "chi2": _finite(self.chi2),
            "max_bias_m_s2": _finite(float(np.max(np.abs(self.bias_m_s2)))),
            "max_deviation_pct": _finite(100.0 * float(np.max(np.abs(self.matrix - np.eye(3))))),
        }
        if self.applied:
            d["bias_m_s2"] = [float(v) for v in self.bias_m_s2]
            d["bias_std_m_s2"] = [_finite(float(v)) for v in self.bias_std_m_s2]
            d["matrix"] = [[float(v) for v in row] for row in self.matrix]
            d["matrix_std"] = [[_finite(float(v)) for v in row] for row in self.matrix_std]
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass
class AccelSelfCalibrationReport:
    """Both sensors' fits and what the fit used: ``with_field`` (the field was uniform and
    its direction entered), ``samples``, ``moving`` samples, ``residual_rms_m_s2`` (the
    shoulder rows), ``field_spread_ut`` / ``still_noise_ut`` (the uniformity check);
    ``reason`` when there was no fit at all."""

    fits: dict[str, AccelFit] = field(default_factory=dict)
    with_field: bool = False
    samples: int = 0
    moving: int = 0
    residual_rms_m_s2: float = float("nan")
    field_spread_ut: float = float("nan")
    still_noise_ut: float = float("nan")
    reason: str = ""

    @property
    def applied(self) -> bool:
        return any(f.applied for f in self.fits.values())

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {name: f.to_json() for name, f in self.fits.items()}
        d.update(
            with_field=self.with_field,
            samples=self.samples,
            moving=self.moving,
            residual_rms_m_s2=_finite(self.residual_rms_m_s2),
            field_spread_uT=_finite(self.field_spread_ut),
            still_noise_uT=_finite(self.still_noise_ut),
        )
        if self.reason:
            d["reason"] = self.reason
        return d


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class _Data:
    """The fit's samples: per sensor smoothed specific force ``a`` (N, 3), ``gam`` Γ
    (N, 3, 3), smoothed field ``m`` (N, 3), raw field ``m_raw`` (N, 3)."""

    a: dict[str, Array]
    gam: dict[str, Array]
    m: dict[str, Array]
    m_raw: dict[str, Array]
    moving: int
    noise_ut: float
    window: int  # samples per smoothing window (correlated residuals)


def _good(s: SensorStream) -> SensorStream:
    """``s`` without the samples no sensor produces (NaN, a zero field, beyond the ranges):
    the grid interpolates across them, and the gap mask leaves out a longer hole."""
    bad = bad_samples(s.acc, s.gyr, s.mag)
    if not bad.any():
        return s
    keep = ~bad
    return SensorStream(s.t[keep], s.acc[keep], s.gyr[keep], s.mag[keep])


def _prepare(streams: dict[str, SensorStream]) -> _Data | str:
    """The samples of the fit, or why there are none."""
    try:
        span = {k: streams[k].until(streams[k].t[0] + FIT_S) for k in SENSORS}
        grid = resample_streams({k: _good(v) for k, v in span.items()})
    except (CalibrationError, KeyError, IndexError) as exc:
        return str(exc) or "both sensors are needed"
    dt = grid.dt
    a, gam, m, m_raw = {}, {}, {}, {}
    moving = np.zeros(len(grid.t), dtype=bool)
    noise = []
    n_still = max(2, round(1.0 / dt))
    for s in SENSORS:
        bias = rest_gyro_bias(grid.gyr[s], grid.acc[s], dt)
        w, wd = smooth_and_derivative(grid.gyr[s] - bias, dt, SMOOTH_S)
        a[s], _ = smooth_and_derivative(grid.acc[s], dt, SMOOTH_S)
        m[s], _ = smooth_and_derivative(grid.mag[s], dt, SMOOTH_S)
        gam[s] = _gamma(w, wd)
        m_raw[s] = grid.mag[s]
        moving |= np.linalg.norm(w, axis=1) > MIN_RATE_RAD_S
        # The magnetometer's noise: its least spread over any second (a rest, where the
        # field does not turn).
        mag = grid.mag[s]
        spread = moving_average(mag**2, n_still) - moving_average(mag, n_still) ** 2
        noise.append(math.sqrt(max(float(np.min(np.mean(spread, axis=1))), 0.0)))
    window = max(1, round(SMOOTH_S / dt))
    ok = grid.usable(slice(None))
    # Rows a smoothing window away from any gap (their values were interpolated across it).
    bad = np.convolve((~ok).astype(np.float64), np.ones(2 * window + 1), mode="same") > 0
    idx = np.flatnonzero(~bad)
    n_moving = int(np.count_nonzero(moving[idx]))
    if n_moving * dt < MIN_MOVING_S:
        return (
            f"too little arm motion ({n_moving * dt:.1f} s of rotation, "
            f"{MIN_MOVING_S:.0f} s needed)"
        )
    if len(idx) > MAX_SAMPLES:
        idx = idx[np.linspace(0, len(idx) - 1, MAX_SAMPLES).astype(np.int64)]
    take = {k: v[idx] for k, v in a.items()}
    return _Data(
        a=take,
        gam={k: v[idx] for k, v in gam.items()},
        m={k: v[idx] for k, v in m.items()},
        m_raw={k: v[idx] for k, v in m_raw.items()},
        moving=n_moving,
        noise_ut=float(np.mean(noise)),
        window=max(1, round(window * len(idx) / max(len(grid.t), 1))),
    )


def _sphere(m: Array) -> tuple[Array, float]:
    """Hard iron (3,) µT and field norm (µT) of the linear sphere fit to ``m`` (N, 3)."""
    x = np.column_stack([2.0 * m, np.ones(len(m))])
    sol = np.linalg.lstsq(x, np.sum(m * m, axis=1), rcond=None)[0]
    h = sol[:3]
    return h, math.sqrt(max(float(sol[3] + h @ h), 1e-6))


def _matrix(e: Array, symmetric: bool) -> Array:
    out: Array = np.eye(3) + (0.5 * (e + e.T) if symmetric else e)
    return out


class _Model:
    """The residuals of the joint fit (module doc) for parameters ``x`` (42,)."""

    def __init__(self, d: _Data, with_field: bool) -> None:
        self.d = d
        self.with_field = with_field

    def parts(self, x: Array) -> tuple[Array, Array, Array]:
        d, sym = self.d, not self.with_field
        fu = (d.a[UPPER] - x[_BU]) @ _matrix(x[_EU].reshape(3, 3), sym).T
        fl = (d.a[LOWER] - x[_BL]) @ _matrix(x[_EL].reshape(3, 3), sym).T
        shoulder = fu + d.gam[UPPER] @ x[_OS]
        elbow_u = fu + d.gam[UPPER] @ x[_OE]
        elbow_l = fl + d.gam[LOWER] @ x[_OL]
        return shoulder, elbow_u, elbow_l

    def residuals(self, x: Array) -> Array:
        shoulder, elbow_u, elbow_l = self.parts(x)
        rows = [
            np.linalg.norm(shoulder, axis=1) - GRAVITY_M_S2,
            np.linalg.norm(elbow_u, axis=1) - np.linalg.norm(elbow_l, axis=1),
        ]
        if self.with_field:
            mu, ml = self.d.m[UPPER] - x[_HU], self.d.m[LOWER] - x[_HL]
            nu = np.linalg.norm(mu, axis=1)
            nl = np.linalg.norm(ml, axis=1)
            rows += [
                np.einsum("ij,ij->i", shoulder, mu) / nu - x[_K],
                np.einsum("ij,ij->i", elbow_u, mu) / nu - np.einsum("ij,ij->i", elbow_l, ml) / nl,
                FIELD_WEIGHT * (nu - x[_FU]),
                FIELD_WEIGHT * (nl - x[_FL]),
            ]
        rows += [
            x[_BU] / BIAS_PRIOR_M_S2,
            x[_BL] / BIAS_PRIOR_M_S2,
            x[_EU] / MATRIX_PRIOR,
            x[_EL] / MATRIX_PRIOR,
        ]
        return np.concatenate(rows)

    def jacobian(self, x: Array) -> Array:
        """d residuals / d x (rows as :meth:`residuals`, 42 columns)."""
        d, sym = self.d, not self.with_field
        shoulder, elbow_u, elbow_l = self.parts(x)
        mat_u = _matrix(x[_EU].reshape(3, 3), sym)
        mat_l = _matrix(x[_EL].reshape(3, 3), sym)
        vu, vl = d.a[UPPER] - x[_BU], d.a[LOWER] - x[_BL]
        n = len(vu)

        def d_matrix(c: Array, v: Array) -> Array:
            """d (c · M v) / d E (N, 9), with c held."""
            out: Array = np.einsum("ni,nj->nij", c, v)
            if sym:
                out = 0.5 * (out + np.swapaxes(out, 1, 2))
            return out.reshape(n, 9)

        def block(c: Array, upper: bool, point: slice) -> Array:
            """d (c · X) / d x (N, 42) for X = M (a − b) + Γ o of one sensor, c held."""
            row = np.zeros((n, _N))
            if upper:
                row[:, _EU], row[:, _BU] = d_matrix(c, vu), -(c @ mat_u)
                row[:, point] = np.einsum("ni,nij->nj", c, d.gam[UPPER])
            else:
                row[:, _EL], row[:, _BL] = d_matrix(c, vl), -(c @ mat_l)
                row[:, point] = np.einsum("ni,nij->nj", c, d.gam[LOWER])
            return row

        def unit(v: Array) -> Array:
            out: Array = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
            return out

        rows = [
            block(unit(shoulder), True, _OS),
            block(unit(elbow_u), True, _OE) - block(unit(elbow_l), False, _OL),
        ]
        if self.with_field:
            mu, ml = d.m[UPPER] - x[_HU], d.m[LOWER] - x[_HL]
            nu = np.linalg.norm(mu, axis=1, keepdims=True)
            nl = np.linalg.norm(ml, axis=1, keepdims=True)
            un, ln = mu / nu, ml / nl

            def d_dir(v: Array, u: Array, norm: Array) -> Array:
                """d (v · u) / d h for u = (m − h)/|m − h| (N, 3)."""
                out: Array = -(v - np.sum(v * u, axis=1, keepdims=True) * u) / norm
                return out

            r3 = block(un, True, _OS)
            r3[:, _HU] = d_dir(shoulder, un, nu)
            r3[:, _K] = -1.0
            r4 = block(un, True, _OE) - block(ln, False, _OL)
            r4[:, _HU] = d_dir(elbow_u, un, nu)
            r4[:, _HL] = -d_dir(elbow_l, ln, nl)
            r5 = np.zeros((n, _N))
            r5[:, _HU], r5[:, _FU] = -FIELD_WEIGHT * un, -FIELD_WEIGHT
            r6 = np.zeros((n, _N))
            r6[:, _HL], r6[:, _FL] = -FIELD_WEIGHT * ln, -FIELD_WEIGHT
            rows += [r3, r4, r5, r6]
        # The prior rows, in the order of :meth:`residuals`: b_U, b_L, E_U, E_L.
        cols = np.r_[np.arange(_N)[_BU], np.arange(_N)[_BL], np.arange(_N)[_EU], np.arange(_N)[_EL]]
        scale = np.r_[np.full(6, BIAS_PRIOR_M_S2), np.full(18, MATRIX_PRIOR)]
        prior = np.zeros((24, _N))
        prior[np.arange(24), cols] = 1.0 / scale
        rows.append(prior)
        return np.vstack(rows)

    def free(self) -> NDArray[np.int64]:
        """The parameters this model uses (without the field: no h, F, K)."""
        keep = np.ones(_N, dtype=bool)
        if not self.with_field:
            for sl in (_HU, _HL):
                keep[sl] = False
            keep[[_FU, _K, _FL]] = False
        out: NDArray[np.int64] = np.flatnonzero(keep)
        return out


#: The robust loss's scale (m/s²): residuals beyond it count linearly (soft L1), so a
#: moment the model does not hold (a bump, a shrug) cannot pull the fit.
LOSS_SCALE_M_S2 = 0.3


@dataclass(frozen=True)
class _Solution:
    x: Array  # free parameters
    r: Array  # residuals
    j: Array  # Jacobian (free columns)
    w: Array  # the robust loss's weights at the solution


def _robust_cost(r: Array) -> float:
    z = (r / LOSS_SCALE_M_S2) ** 2
    return float(np.sum(np.sqrt(1.0 + z) - 1.0))


def _solve(model: _Model, x0: Array, free: NDArray[np.int64], iterations: int = 60) -> _Solution:
    """Levenberg-Marquardt on the soft-L1 loss by iteratively reweighted least squares,
    with the analytic Jacobian (42 parameters: the normal equations are small, where a
    generic solver would factor the whole Jacobian at every step)."""
    full = x0.copy()

    def at(xf: Array) -> Array:
        out = full.copy()
        out[free] = xf
        return out

    x = x0[free].copy()
    r = model.residuals(at(x))
    cost = _robust_cost(r)
    lam = 1e-3
    for _ in range(iterations):
        j = model.jacobian(at(x))[:, free]
        w = 1.0 / np.sqrt(1.0 + (r / LOSS_SCALE_M_S2) ** 2)
        h = j.T @ (w[:, None] * j)
        g = j.T @ (w * r)
        damp = np.diag(np.maximum(np.diag(h), 1e-12))
        for _ in range(12):
            try:
                dx = -np.linalg.solve(h + lam * damp, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            r_new = model.residuals(at(x + dx))
            cost_new = _robust_cost(r_new)
            if np.isfinite(cost_new) and cost_new <= cost:
                break
            lam *= 10.0
        else:
            break  # no step lowers the cost: a minimum
        x, r = x + dx, r_new
        done = cost - cost_new <= 1e-10 * max(cost, 1e-12)
        cost = cost_new
        lam = max(lam / 10.0, 1e-9)
        if done:
            break
    j = model.jacobian(at(x))[:, free]
    w = 1.0 / np.sqrt(1.0 + (r / LOSS_SCALE_M_S2) ** 2)
    return _Solution(x, r, j, w)


def fit_accelerometers(
    streams: dict[str, SensorStream],
    imu_calibrated: Collection[str] = (),
    limits: AccelScaleLimits | None = None,
) -> AccelSelfCalibrationReport:
    """Both accelerometers' corrections from ``streams`` (raw readings; see module doc).
    ``imu_calibrated``: sensors whose readings an IMU calibration already corrected (they
    are fitted with the others — the joint model needs both — but never corrected again)."""
    lim = limits or AccelScaleLimits()
    report = AccelSelfCalibrationReport()
    d = _prepare(streams)
    if isinstance(d, str):
        report.reason = d
        return report
    report.samples = len(d.a[UPPER])
    report.moving = d.moving
    report.still_noise_ut = d.noise_ut
    # Uniform field? The raw field's norm about the sphere fit's centre, against its noise.
    spreads = []
    x0 = np.zeros(_N)
    for s, sl_h, i_f in ((UPPER, _HU, _FU), (LOWER, _HL, _FL)):
        h, f_norm = _sphere(d.m[s])
        x0[sl_h], x0[i_f] = h, f_norm
        spreads.append(float(np.std(np.linalg.norm(d.m_raw[s] - h, axis=1))))
    report.field_spread_ut = max(spreads)
    noise = max(d.noise_ut, 0.15)  # the AK8963's resolution: the least noise a reading has
    report.with_field = report.field_spread_ut <= lim.max_norm_ratio * noise
    x0[_K] = float(
        np.median(np.einsum("ij,ij->i", d.a[UPPER], d.m[UPPER] - x0[_HU])) / max(x0[_FU], 1e-6)
    )
    model = _Model(d, report.with_field)
    free = model.free()

    sol = _solve(model, x0, free)
    x = x0.copy()
    x[free] = sol.x
    n = report.samples
    n_data = len(sol.r) - 24  # the prior rows are last
    e = sol.r[:n_data]
    report.residual_rms_m_s2 = float(np.sqrt(np.mean(e[:n] ** 2)))
    j = np.sqrt(sol.w)[:, None] * sol.j
    sigma2 = d.window * float(np.mean(e**2)) * n_data / max(n_data - len(free), 1)
    cov_free = sigma2 * np.linalg.pinv(j.T @ j)
    std = np.full(_N, np.nan)
    std[free] = np.sqrt(np.maximum(np.diag(cov_free), 0.0))
    sym = not report.with_field
    for s, sl_e, sl_b in ((UPPER, _EU, _BU), (LOWER, _EL, _BL)):
        fit = AccelFit(
            matrix=_matrix(x[sl_e].reshape(3, 3), sym),
            bias_m_s2=x[sl_b].copy(),
            matrix_std=std[sl_e].reshape(3, 3),
            bias_std_m_s2=std[sl_b].copy(),
        )
        z_m = (fit.matrix - np.eye(3)) / np.hypot(fit.matrix_std, MODEL_ERROR)
        z_b = fit.bias_m_s2 / np.hypot(fit.bias_std_m_s2, MODEL_ERROR_BIAS_M_S2)
        # Without the field the matrix is symmetric: its off-diagonal pairs count twice
        # here, against the same 12-degree threshold (a stricter test).
        fit.chi2 = float(np.sum(z_m**2) + np.sum(z_b**2))
        fit.reason = _refusal(fit, report, lim, s in imu_calibrated)
        fit.applied = not fit.reason
        report.fits[s] = fit
    return report


def _refusal(
    fit: AccelFit, report: AccelSelfCalibrationReport, lim: AccelScaleLimits, calibrated: bool
) -> str:
    """Why ``fit`` is not applied ("" when it is)."""
    dev = float(np.max(np.abs(fit.matrix - np.eye(3))))
    big = float(np.max(np.abs(fit.bias_m_s2)))
    if calibrated:
        return "the sensor's readings are corrected by its IMU calibration"
    finite = np.all(np.isfinite(fit.matrix)) and np.all(np.isfinite(fit.bias_m_s2))
    if not (finite and math.isfinite(report.residual_rms_m_s2) and math.isfinite(fit.chi2)):
        return "the fit did not converge"
    if report.residual_rms_m_s2 > lim.max_residual_m_s2:
        return (
            f"the motion does not fit an arm turning about a fixed shoulder "
            f"(residual {report.residual_rms_m_s2:.2f} m/s²)"
        )
    if big > lim.max_bias_m_s2 or dev > lim.max_deviation:
        return f"implausible correction (offset {big:.2f} m/s², matrix {100 * dev:.1f} %)"
    if fit.chi2 < lim.min_chi2:
        return f"no significant error (chi2 {fit.chi2:.1f})"
    return ""


def accel_corrected_streams(
    streams: dict[str, SensorStream], imu_calibrated: Collection[str] = ()
) -> tuple[dict[str, SensorStream], AccelSelfCalibrationReport]:
    """``streams`` with each applied accelerometer correction (others unchanged) and the
    report. Runs before anything else reads the accelerometers (still pose, swing)."""
    report = fit_accelerometers(streams, imu_calibrated)
    return with_accel_fits(streams, report.fits), report


def with_accel_fits(
    streams: dict[str, SensorStream], fits: dict[str, AccelFit]
) -> dict[str, SensorStream]:
    """``streams`` with each applied correction of ``fits`` (sensor → fit) applied; the
    others unchanged."""
    return {n: fits[n].apply(s) if n in fits and fits[n].applied else s for n, s in streams.items()}


def _triad(f: Array, m: Array) -> Array:
    """``q_ENU_sensor`` (4,) from one specific force and field (sensor axes)."""
    from threedarm_gui.core.triad import triad_quaternion

    out: Array = triad_quaternion(f[None, :], m[None, :])[0]
    return out


def accel_corrected_calibration(
    calibration: BodyCalibration, fits: Mapping[str, AccelFit]
) -> BodyCalibration:
    """``calibration`` (made from raw readings) for readings corrected by the applied
    ``fits``, with the corrections stored for the tracker to apply (``accel_matrix_*``,
    ``accel_bias_*_m_s2``). Per corrected sensor, its still-pose specific force ``f₀``
    becomes ``f₁ = A (f₀ − b)`` and its dip is taken against that. Aligned calibration: the
    still pose's TRIAD orientation from ``(f₁, m₀)`` instead of ``(f₀, m₀)`` changes the
    sensor's tilt — its sensor-to-segment rotation — and its magnetic heading (by up to
    tan(dip) times the tilt change): the upper one turns GB, the difference the forearm's
    heading offset; the changes are applied on top of any refinement already made. Other
    calibrations (the swing's heading is not magnetic): the sensor-to-segment rotation turns
    by the least rotation that takes ``f̂₁`` onto ``f̂₀``, so the segment hangs in the still pose
    as it did. This is what calibrating from corrected readings gives, up to the average of
    the still pose's samples against the TRIAD of their means (the tests compare the two).
    Sensors already corrected, or whose calibration holds no still-pose means, are left
    as they are."""
    changes: dict[str, Any] = {}
    heading_change = {UPPER: 0.0, LOWER: 0.0}
    aligned = calibration.method == "aligned"
    for name, fit in fits.items():
        if not fit.applied or calibration.accel_corrected(name):
            continue
        f0 = getattr(calibration, f"still_force_{name}_m_s2")
        m0 = getattr(calibration, f"still_field_{name}_uT")
        if f0 is None or m0 is None:
            continue
        f0 = np.asarray(f0, dtype=np.float64)
        m0 = np.asarray(m0, dtype=np.float64)
        f1 = fit.matrix @ (f0 - fit.bias_m_s2)
        s2s = getattr(calibration, f"{name}_sensor_to_segment")
        if aligned:
            h0, tilt0 = heading_and_tilt(_triad(f0, m0))
            h1, tilt1 = heading_and_tilt(_triad(f1, m0))
            turn = qt.multiply(qt.conjugate(tilt0), tilt1)
            heading_change[name] = math.remainder(h1 - h0, 2 * math.pi)
        else:
            turn = qt.shortest_arc(f1, f0)
        changes[f"{name}_sensor_to_segment"] = qt.normalize(qt.multiply(s2s, turn))
        up = f1 / np.linalg.norm(f1)
        dip = math.asin(float(np.clip(-(m0 @ up) / np.linalg.norm(m0), -1.0, 1.0)))
        changes[f"mag_dip_{name}_rad"] = dip
        changes[f"still_force_{name}_m_s2"] = f1
        changes[f"accel_matrix_{name}"] = fit.matrix.copy()
        changes[f"accel_bias_{name}_m_s2"] = fit.bias_m_s2.copy()
    if not changes:
        return calibration
    if aligned:
        du, dl = heading_change[UPPER], heading_change[LOWER]
        changes["q_enu_gb"] = qt.normalize(
            qt.multiply(qt.from_axis_angle([0.0, 0.0, 1.0], du), calibration.q_enu_gb)
        )
        changes["lower_heading_offset_rad"] = math.remainder(
            calibration.lower_heading_offset_rad + dl - du, 2 * math.pi
        )
    return dataclasses.replace(calibration, **changes)


class AccelSelfCalibrator(LiveSelfCalibration):
    """Live: :func:`fit_accelerometers` on the raw samples that follow a calibration (as
    :func:`accel_corrected_streams` for a file). Feed it the samples from ``preroll_s``
    before the calibration on. From ``min_fit_s`` of upper-sensor time after the pre-roll,
    every ``retry_every_s`` it fits both sensors; it is :attr:`done` at the first fit that
    corrects a sensor, or when the samples cover ``FIT_S``. Then :attr:`fits` holds the
    applied ones (for :func:`accel_corrected_calibration`) and :attr:`report` the last fit's
    report. The tracker keeps receiving raw readings and applies the correction itself, so
    the fit never sees corrected and raw samples mixed."""

    def __init__(
        self,
        calibration: BodyCalibration,
        *,
        preroll_s: float = 2.0,
        min_fit_s: float = 60.0,
        retry_every_s: float = 15.0,
        imu_calibrated: Collection[str] = (),
        limits: AccelScaleLimits | None = None,
    ) -> None:
        self.preroll_s = preroll_s
        self.min_fit_s = min_fit_s
        self.retry_every_s = retry_every_s
        self.limits = limits
        self._skip = set(imu_calibrated) | {s for s in SENSORS if calibration.accel_corrected(s)}
        self._buf = LiveFitBuffer(
            SENSORS, preroll_s=preroll_s, span_s=FIT_S, first_s=min_fit_s,
            retry_every_s=retry_every_s,
        )  # fmt: skip
        self.report = AccelSelfCalibrationReport()
        self.fits: dict[str, AccelFit] = {}
        self.done = all(s in self._skip for s in SENSORS)

    def _attempt(self, final: bool) -> None:
        report = fit_accelerometers(self._buf.streams(), self._skip, self.limits)
        self.report = report
        applied = {n: f for n, f in report.fits.items() if f.applied}
        if applied or final:
            self.fits = applied
            self.done = True
            self._buf.clear()
