"""Gyroscope scale and cross-axis errors, found from a session's own magnetometer.

A MEMS gyro reads ``g = T ω + b`` with a scale and cross-axis matrix ``T`` a few percent
from the identity (MPU-9250 datasheet: sensitivity ±3 %, cross-axis ±2 %). The still pose
removes ``b`` but cannot see ``T``, and a 3 % scale error turns into degrees of orientation
error within one arm movement. The magnetometer sees the same rotation: in a uniform field
the field in sensor axes, minus the sensor's own hard iron ``h``, turns with the body rate,

    d(m − h)/dt = (m − h) × ω,      ω = M (g − b),   M = T⁻¹,

so over a short window ``[s, e]`` of a moving sensor (trapezoid rule on the samples)

    m(e) − m(s) = Σᵢ Δtᵢ (m̄ᵢ − h) × (M w̄ᵢ),    w = g − b,

which is linear in ``M`` for a given ``h`` and linear in ``h`` for a given ``M``: both are
found together by Gauss-Newton over every window with rotation. The windows are
integrals, so no noisy derivative of the field is taken.

Applied only when the data says so (each sensor on its own):

* the field is uniform where the sensor went: the spread of ``|m̄ − h|`` over the windows
  is at most ``max_norm_ratio`` times what the magnetometer's own noise in the still pose
  gives it (σ/√2 per axis for the mean of two samples; a magnetised object nearby bends the
  field along the path, and the model then takes the field's change for a rotation);
* the correction is significant: χ² of ``M − I`` against its standard errors, from a
  jackknife over time blocks (it holds the errors that are correlated in time) and the
  model's own error (``MODEL_ERROR``), at least
  the 1 % point of χ² with 9 degrees of freedom (on sensors without scale errors a fit of
  ``M − I`` within its errors would only add noise);
* the correction is plausible: no entry of ``M − I`` beyond ``max_deviation``.

The fit uses the first ``FIT_S`` seconds after the still pose (a shift's session is not
read whole). A magnetometer with soft-iron or scale errors of its own makes ``|m − h|``
vary as it turns and fails the uniformity check: the gyros are then left as they are.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.gyro_elbow_fit import fit_from_elbow
from threedarm_gui.core.gyro_gravity_fit import fit_from_gravity
from threedarm_gui.core.live_fit_buffer import LiveFitBuffer, LiveSelfCalibration
from threedarm_gui.core.samples import SensorStream

Array = NDArray[np.float64]

SENSORS = ("upper", "lower")
#: Seconds after the still pose the fit looks at.
FIT_S = 300.0
#: The 1 % points of χ² with 9 and 6 degrees of freedom.
CHI2_9_P01 = 21.666
CHI2_6_P01 = 16.812
#: Error of the fit's model (fraction) that the jackknife cannot see, since every block has
#: it: on synthetic turns of up to 4.5 rad/s at 100 Hz (``tests/core``) the fit was up to
#: 0.2 % off where its jackknife said 0.1 %. Added to the standard errors of the χ² test.
MODEL_ERROR = 0.002
#: The AK8963's resolution (µT per count): the least noise a magnetometer reading has.
MAG_RESOLUTION_UT = 0.15


@dataclass(frozen=True)
class GyroScaleLimits:
    """``window_s``: length of each window (s); ``min_rate_rad_s``: the least mean rate of a
    window that is used; ``min_windows``: the least number of such windows; ``blocks``:
    time blocks of the jackknife; ``max_norm_ratio``, ``min_chi2``, ``max_deviation``: the
    checks of the module doc; ``iterations``: most Gauss-Newton steps."""

    window_s: float = 0.1
    min_rate_rad_s: float = math.radians(20.0)
    min_windows: int = 200
    blocks: int = 8
    max_norm_ratio: float = 1.5
    min_chi2: float = CHI2_9_P01
    max_deviation: float = 0.10
    iterations: int = 10


@dataclass
class GyroScaleFit:
    """One sensor's result: ``matrix`` ``M`` (3, 3) with standard errors ``std`` (3, 3),
    ``hard_iron_ut`` (3,), ``chi2`` of ``M − I``, ``windows`` used, the spread of the
    corrected field norm and the still pose's magnetometer noise (µT), ``applied`` and,
    when not, ``reason``."""

    matrix: Array = field(default_factory=lambda: np.eye(3))
    std: Array = field(default_factory=lambda: np.full((3, 3), np.nan))
    hard_iron_ut: Array = field(default_factory=lambda: np.zeros(3))
    chi2: float = float("nan")
    windows: int = 0
    field_norm_std_ut: float = float("nan")
    noise_ut: float = float("nan")
    applied: bool = False
    reason: str = ""
    #: What the rotation was measured against: ``"field"`` (the magnetometer), or where the
    #: field was not uniform ``"gravity"`` (the upper sensor,
    #: :mod:`~threedarm_gui.core.gyro_gravity_fit`) or ``"elbow"`` (the forearm sensor against
    #: the upper one, :mod:`~threedarm_gui.core.gyro_elbow_fit`); then also the point in
    #: sensor axes (m: the shoulder, or the elbow in forearm-sensor axes), the window
    #: equations' RMS moving and at rest (m/s²) and why the field was not used.
    reference: str = "field"
    point_m: Array | None = None
    field_reason: str = ""
    residual_rms_m_s2: float = float("nan")
    noise_rms_m_s2: float = float("nan")
    #: ``"elbow"``: the forearm's clock offset the fit found with it (forearm stamp − upper
    #: stamp, s; it is reported, the tracker keeps the calibration's).
    lower_time_offset_s: float = float("nan")

    @property
    def max_deviation(self) -> float:
        """Largest entry of ``|M − I|`` (fraction)."""
        return float(np.max(np.abs(self.matrix - np.eye(3))))

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "applied": self.applied,
            "windows": self.windows,
            "max_deviation_pct": _finite(100.0 * self.max_deviation),
            "chi2": _finite(self.chi2),
            "field_norm_std_uT": _finite(self.field_norm_std_ut),
            "still_noise_uT": _finite(self.noise_ut),
            "reference": self.reference,
        }
        if self.point_m is not None:
            d["point_m"] = [float(v) for v in self.point_m]
        if self.field_reason:
            d["field_reason"] = self.field_reason
        if self.reference != "field":
            d["residual_rms_m_s2"] = _finite(self.residual_rms_m_s2)
            d["noise_rms_m_s2"] = _finite(self.noise_rms_m_s2)
        if self.reference == "elbow":
            d["lower_time_offset_s"] = _finite(self.lower_time_offset_s)
        if self.applied:
            d["matrix"] = [[float(v) for v in row] for row in self.matrix]
            d["matrix_std"] = [[_finite(v) for v in row] for row in self.std]
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass
class GyroSelfCalibrationReport:
    """Both sensors' fits (``upper``, ``lower``)."""

    fits: dict[str, GyroScaleFit] = field(default_factory=dict)

    @property
    def applied(self) -> bool:
        return any(f.applied for f in self.fits.values())

    def to_json(self) -> dict[str, Any]:
        return {name: f.to_json() for name, f in self.fits.items()}


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class _Windows:
    """Per window w of L sample intervals: the field change ``dm`` (W, 3) µT; the linear map
    ``p`` (W, 3, 9) with ``p a = Σᵢ Δtᵢ m̄ᵢ × (M w̄ᵢ)`` for ``a = M`` row-major (µT), and the
    integrated rate ``theta = Σᵢ Δtᵢ w̄ᵢ`` (W, 3) rad, which carry the hard iron's part,
    ``−h × (M θ)``; and the midpoint fields ``mm`` (W, L, 3) µT for the uniformity check."""

    dm: Array
    p: Array
    theta: Array
    mm: Array

    def __len__(self) -> int:
        return int(self.dm.shape[0])

    def take(self, idx: NDArray[np.int64]) -> _Windows:
        return _Windows(self.dm[idx], self.p[idx], self.theta[idx], self.mm[idx])


def _windows(s: SensorStream, t_from: float, t_to: float, bias: Array,
             lim: GyroScaleLimits) -> _Windows | None:  # fmt: skip
    """The moving windows of ``s`` between ``t_from`` and ``t_to`` (s); None if too few."""
    t = np.asarray(s.t, dtype=np.float64)
    i0, i1 = np.searchsorted(t, [t_from, t_to])
    if i1 - i0 < 3:
        return None
    t = t[i0:i1]
    w = np.asarray(s.gyr[i0:i1], dtype=np.float64) - bias
    m = np.asarray(s.mag[i0:i1], dtype=np.float64)
    dt = np.diff(t)
    nominal = float(np.median(dt))
    if not nominal > 0.0:
        return None
    n = max(2, round(lim.window_s / nominal))
    starts = np.arange(0, len(t) - n, n)
    if starts.size == 0:
        return None
    idx = starts[:, None] + np.arange(n + 1)[None, :]  # (W, n + 1) sample indices
    finite = np.all(np.isfinite(w), axis=1) & np.all(np.isfinite(m), axis=1)
    h = dt[idx[:, :-1]]
    ok = np.all(finite[idx], axis=1) & np.all(h < 1.5 * nominal, axis=1)  # no gap, no NaN
    ok &= np.linalg.norm(np.where(finite[:, None], w, 0.0), axis=1)[idx].mean(axis=1) >= (
        lim.min_rate_rad_s
    )
    idx, h = idx[ok], h[ok]
    if idx.shape[0] == 0:
        return None
    mm = 0.5 * (m[idx[:, 1:]] + m[idx[:, :-1]])
    ww = 0.5 * (w[idx[:, 1:]] + w[idx[:, :-1]]) * h[..., None]  # Δt w̄, rad
    # (m̄ × (M w̄))_r = Σ_k [m̄]×[r, k] Σ_c M[k, c] w̄_c: the map's entry (r, 3k + c).
    p = np.einsum("wlrk,wlc->wrkc", _skew(mm), ww).reshape(len(idx), 3, 9)
    return _Windows(m[idx[:, -1]] - m[idx[:, 0]], p, ww.sum(axis=1), mm)


def _skew(v: Array) -> Array:
    """``[v]×`` (..., 3, 3) of vectors (..., 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [np.stack([z, -v[..., 2], v[..., 1]], -1),
         np.stack([v[..., 2], z, -v[..., 0]], -1),
         np.stack([-v[..., 1], v[..., 0], z], -1)], -2,
    )  # fmt: skip


def _solve(
    win: _Windows, iterations: int, start: tuple[Array, Array] | None = None
) -> tuple[Array, Array]:
    """``M`` (3, 3) and ``h`` (3,) by Gauss-Newton on ``dm = p a − h × (M θ)``, jointly:
    the two are coupled (alternating between them crawled along that valley and stopped a
    percent off on an elbow-and-pronation movement with a 5 µT hard iron)."""
    a, h = (np.eye(3).reshape(9), np.zeros(3)) if start is None else (
        start[0].reshape(9).copy(), start[1].copy()
    )  # fmt: skip
    dm = win.dm.reshape(-1)
    n = len(win)
    for _ in range(iterations):
        v = win.theta @ a.reshape(3, 3).T  # M θ per window
        pred = (win.p @ a).reshape(-1) - np.cross(h, v).reshape(-1)
        # ∂/∂a: p − [h]× ⊗ θ (entry (r, 3k + c) is [h]×[r, k] θ_c); ∂/∂h: [M θ]×.
        ja = win.p - np.einsum("rk,wc->wrkc", _skew(h), win.theta).reshape(n, 3, 9)
        jac = np.concatenate([ja, _skew(v)], axis=2).reshape(-1, 12)
        step = np.linalg.lstsq(jac, dm - pred, rcond=None)[0]
        a, h = a + step[:9], h + step[9:]
        if np.max(np.abs(step[:9])) < 1e-9:
            break
    return a.reshape(3, 3), h


def fit_gyro_matrix(
    stream: SensorStream,
    bias_rad_s: Array,
    t_still_end: float,
    still_s: float,
    limits: GyroScaleLimits | None = None,
    about_fixed_point: bool = False,
) -> GyroScaleFit:
    """Fit ``M`` of one sensor from its samples in the first ``FIT_S`` s after
    ``t_still_end`` (s); the still pose (the ``still_s`` s before it) gives the
    magnetometer's noise. ``bias_rad_s`` (3,): the still pose's gyro offset.
    ``about_fixed_point``: the sensor's segment turns about a point fixed in the room (the
    upper arm about the shoulder); where the field is not uniform, its rotation is then
    measured against gravity instead (:mod:`~threedarm_gui.core.gyro_gravity_fit`)."""
    lim = limits or GyroScaleLimits()
    fit = GyroScaleFit()
    bias = np.asarray(bias_rad_s, dtype=np.float64)
    t = np.asarray(stream.t)
    rest = (t >= t_still_end - still_s / 2) & (t < t_still_end)  # the settled half
    mag_rest = np.asarray(stream.mag)[rest]
    mag_rest = mag_rest[np.all(np.isfinite(mag_rest), axis=1)]
    noise = float(np.mean(np.std(mag_rest, axis=0))) if len(mag_rest) >= 10 else math.nan
    fit.noise_ut = max(noise, MAG_RESOLUTION_UT) if math.isfinite(noise) else math.nan
    win = _windows(stream, t_still_end, t_still_end + FIT_S, bias, lim)
    fit.windows = 0 if win is None else len(win)
    if win is None or len(win) < lim.min_windows or not math.isfinite(fit.noise_ut):
        fit.reason = (
            f"too little rotation: {fit.windows} windows of {lim.window_s:g} s above "
            f"{math.degrees(lim.min_rate_rad_s):.0f} °/s (need {lim.min_windows})"
            if math.isfinite(fit.noise_ut)
            else "no still pose to measure the field's noise"
        )
        return fit
    fit.matrix, fit.hard_iron_ut = _solve(win, lim.iterations)
    if not (np.all(np.isfinite(fit.matrix)) and np.all(np.isfinite(fit.hard_iron_ut))):
        fit.matrix, fit.hard_iron_ut = np.eye(3), np.zeros(3)
        fit.reason = "the fit did not converge"
        return fit
    blocks = np.array_split(np.arange(len(win)), lim.blocks)
    full = (fit.matrix, fit.hard_iron_ut)
    everything = np.arange(len(win))
    jack = np.array([_solve(win.take(np.setdiff1d(everything, b)), 4, full)[0] for b in blocks])
    k = len(blocks)
    fit.std = np.sqrt((k - 1) / k * np.sum((jack - jack.mean(axis=0)) ** 2, axis=0))
    z = (fit.matrix - np.eye(3)) / np.hypot(fit.std, MODEL_ERROR)
    fit.chi2 = float(np.sum(z**2))
    norms = np.linalg.norm(win.mm - fit.hard_iron_ut, axis=2)
    fit.field_norm_std_ut = float(np.std(norms))
    noise_spread = fit.noise_ut / math.sqrt(2.0)  # of the mean of two samples
    if fit.field_norm_std_ut > lim.max_norm_ratio * noise_spread:
        fit.reason = (
            f"field not uniform where the sensor moved: its norm spreads by "
            f"{fit.field_norm_std_ut:.2f} µT, noise alone gives {noise_spread:.2f} µT"
        )
    else:
        _judge(fit, lim)
    if not fit.applied and about_fixed_point and fit.reason.startswith("field not uniform"):
        return _fit_against_gravity(stream, bias, t_still_end, rest, fit, lim)
    return fit


def _fit_against_gravity(
    stream: SensorStream, bias: Array, t_still_end: float, rest: NDArray[np.bool_],
    field_fit: GyroScaleFit, lim: GyroScaleLimits,
) -> GyroScaleFit:  # fmt: skip
    """The gravity fit of a sensor that turns about a fixed point, with the field fit's
    checks (significance, plausibility): used where the field was not uniform."""
    t = np.asarray(stream.t)[rest]
    span = (float(t[0]), float(t[-1]) + 1e-9) if len(t) else (t_still_end, t_still_end)
    g = fit_from_gravity(
        stream, bias, span, t_still_end, t_still_end + FIT_S,
        window_s=lim.window_s, min_rate_rad_s=lim.min_rate_rad_s,
        min_windows=lim.min_windows, blocks=lim.blocks, iterations=lim.iterations,
    )  # fmt: skip
    return _referenced_fit(
        "gravity", g.matrix, g.std, g.windows, g.point_m, g.residual_rms_m_s2,
        g.noise_rms_m_s2, g.reason, field_fit, lim,
    )  # fmt: skip


def _referenced_fit(
    reference: str, matrix: Array, std: Array, windows: int, point_m: Array,
    residual: float, noise: float, reason: str, field_fit: GyroScaleFit,
    lim: GyroScaleLimits,
) -> GyroScaleFit:  # fmt: skip
    """A fit against ``reference`` (``gravity``, ``elbow``) as a :class:`GyroScaleFit`,
    judged by the field fit's checks unless it was refused already (``reason``)."""
    fit = GyroScaleFit(
        matrix=matrix, std=std, windows=windows,
        field_norm_std_ut=field_fit.field_norm_std_ut, noise_ut=field_fit.noise_ut,
        reference=reference, point_m=point_m, field_reason=field_fit.reason,
        residual_rms_m_s2=residual, noise_rms_m_s2=noise,
    )  # fmt: skip
    z = (matrix - np.eye(3)) / np.hypot(std, MODEL_ERROR)
    fit.chi2 = float(np.sum(z**2))
    if reason:
        fit.reason = reason
    else:
        _judge(fit, lim)
    return fit


def _judge(fit: GyroScaleFit, lim: GyroScaleLimits) -> None:
    """Set ``fit.applied``, or ``fit.reason``: the correction must be plausible and
    significant."""
    if not (fit.max_deviation <= lim.max_deviation and math.isfinite(fit.chi2)):
        fit.reason = (
            f"implausible correction: {100 * fit.max_deviation:.1f} % "
            f"(a gyro's scale and cross-axis errors are a few %)"
        )
    elif fit.chi2 < lim.min_chi2:
        fit.reason = f"no significant scale error (χ² {fit.chi2:.1f} < {lim.min_chi2:.1f})"
    else:
        fit.applied = True


def trusted_upper_matrix(
    calibration: BodyCalibration, upper_fit: GyroScaleFit | None, imu_calibrated: Collection[str]
) -> Array | None:
    """The upper gyro's correction when it can be the forearm's reference: a matrix the
    calibration has, an IMU calibration (the identity), an applied fit, or a fit that found
    no significant error or an arm that never turned fast enough to fit (the identity);
    None otherwise (unknown, or refused)."""
    if calibration.gyro_matrix_upper is not None:
        return np.asarray(calibration.gyro_matrix_upper, dtype=np.float64)
    if "upper" in imu_calibrated:
        return np.eye(3)
    if upper_fit is None:
        return None
    if upper_fit.applied:
        return upper_fit.matrix
    if upper_fit.reason.startswith("no significant"):
        return np.eye(3)
    # An upper arm that never turned at ``min_rate_rad_s`` (20 °/s) for a window: a few %
    # of scale error of so little rotation is below what the elbow fit resolves.
    still = upper_fit.reason.startswith("too little") and not upper_fit.windows
    return np.eye(3) if still else None


def against_elbow(
    field_fit: GyroScaleFit,
    streams: dict[str, SensorStream],
    calibration: BodyCalibration,
    upper_matrix: Array | None,
    t_still_end: float,
    still_s: float,
    limits: GyroScaleLimits | None = None,
) -> GyroScaleFit:
    """The forearm's fit against the upper gyro through the elbow
    (:mod:`~threedarm_gui.core.gyro_elbow_fit`) where the upper gyro can be the reference and
    the field fit refused a field that is not uniform, or passed but disagrees with the
    elbow's beyond their errors (:func:`symmetric_disagreement` at least ``CHI2_6_P01``);
    ``field_fit`` otherwise."""
    refused = not field_fit.applied and field_fit.reason.startswith("field not uniform")
    if not (refused or field_fit.applied):
        return field_fit
    if upper_matrix is None or "upper" not in streams or "lower" not in streams:
        return field_fit
    lim = limits or GyroScaleLimits()
    e = fit_from_elbow(
        streams["upper"], streams["lower"], calibration.gyro_bias_upper_rad_s,
        calibration.gyro_bias_lower_rad_s, upper_matrix, calibration.lower_time_offset_s,
        (t_still_end - still_s / 2, t_still_end), t_still_end, t_still_end + FIT_S,
        min_rate_rad_s=lim.min_rate_rad_s, blocks=lim.blocks, iterations=lim.iterations,
    )  # fmt: skip
    fit = _referenced_fit(
        "elbow", e.matrix, e.std, e.windows, e.elbow_lower_m, e.residual_rms_m_s2,
        e.noise_rms_m_s2, e.reason, field_fit, lim,
    )  # fmt: skip
    fit.lower_time_offset_s = e.lower_time_offset_s
    if refused:
        return fit
    # The field fit passed its checks; the elbow's is the second opinion. A field that
    # bends along a repeated path while its norm stays put passes the uniformity check and
    # biases the field fit (by 1-4 % on realistic flexion + pronation near a magnet); the
    # elbow does not see the field. Where the two agree within their errors the field
    # fit, the more precise, stays.
    if e.reason:
        return field_fit
    chi2 = symmetric_disagreement(field_fit.matrix, field_fit.std, e.matrix, e.std)
    if not chi2 >= CHI2_6_P01:
        return field_fit
    fit.field_reason = (
        f"field fit disagrees with the elbow's (χ² {chi2:.1f} ≥ {CHI2_6_P01:.1f}): "
        f"the field bends along the path"
    )
    return fit


def symmetric_disagreement(m1: Array, std1: Array, m2: Array, std2: Array) -> float:
    """χ² (6 degrees of freedom) of the symmetric part of ``m1 − m2`` (3, 3) against the
    standard errors ``std1``, ``std2`` (3, 3) and ``MODEL_ERROR``, entries taken as
    independent. Only the symmetric part: the field fit gives the gyro in the
    magnetometer's axes, the elbow's in the accelerometer's, and the small turn between
    the two chips is antisymmetric to first order (``(I + [δ]×) M − M ≈ [δ]×``)."""
    var = np.asarray(std1) ** 2 + np.asarray(std2) ** 2 + MODEL_ERROR**2
    d = np.asarray(m1) - np.asarray(m2)
    sym, sym_var = 0.5 * (d + d.T), 0.25 * (var + var.T)
    sym_var[np.diag_indices(3)] = np.diag(var)
    upper = np.triu_indices(3)
    return float(np.sum(sym[upper] ** 2 / sym_var[upper]))


def _needs_fit(calibration: BodyCalibration, sensor: str, imu_calibrated: Collection[str]) -> bool:
    """Whether ``sensor``'s gyro is fitted: it has no matrix yet and no IMU calibration."""
    return getattr(calibration, f"gyro_matrix_{sensor}") is None and sensor not in imu_calibrated


def self_calibrate_gyros(
    calibration: BodyCalibration,
    streams: dict[str, SensorStream],
    t_still_end: float,
    still_s: float = 10.0,
    limits: GyroScaleLimits | None = None,
    imu_calibrated: Collection[str] = (),
) -> tuple[BodyCalibration, GyroSelfCalibrationReport]:
    """``calibration`` with each sensor's gyro matrix set where its fit passes the checks,
    and the report. Sensors that already have a matrix keep it (no fit). Sensors in
    ``imu_calibrated`` (corrected by an IMU calibration) are not fitted: their gyro was
    calibrated against their own accelerometer, the frame the tracker fuses it with, and a
    fit to the magnetometer would turn it to the magnetometer's axes, which on a real board
    (and in the simulator) differ from the accelerometer's by the chips' misalignment."""
    report = GyroSelfCalibrationReport()
    changes: dict[str, Any] = {}
    for sensor in SENSORS:
        if sensor not in streams or not _needs_fit(calibration, sensor, ()):
            continue
        if sensor in imu_calibrated:
            report.fits[sensor] = GyroScaleFit(reason="the sensor has an IMU calibration")
            continue
        bias = getattr(calibration, f"gyro_bias_{sensor}_rad_s")
        fit = fit_gyro_matrix(
            streams[sensor], bias, t_still_end, still_s, limits, about_fixed_point=sensor == "upper"
        )
        if sensor == "lower":
            upper = trusted_upper_matrix(calibration, report.fits.get("upper"), imu_calibrated)
            fit = against_elbow(fit, streams, calibration, upper, t_still_end, still_s, limits)
        report.fits[sensor] = fit
        if fit.applied:
            changes[f"gyro_matrix_{sensor}"] = fit.matrix
    if changes:
        calibration = dataclasses.replace(calibration, **changes)
    return calibration, report


def gyro_corrected_config(
    streams: dict[str, SensorStream], config: Any, imu_calibrated: Collection[str] = ()
) -> tuple[Any, GyroSelfCalibrationReport | None]:
    """Batch: the ``TrackerConfig`` ``config`` (with its calibration: after the aligned
    refinement or a swing calibration) with the gyro matrices the session's first minutes
    give (:func:`self_calibrate_gyros`), and the report; ``config`` unchanged and None for
    the per-sensor comparison filters or when there is no calibration yet."""
    from threedarm_gui.core.pipeline import STREAMING_FILTERS

    if config.calibration is None or config.filter not in STREAMING_FILTERS:
        return config, None
    starts = [float(s.t[0]) for s in streams.values() if len(s)]
    if not starts:
        return config, None
    t_still_end = min(starts) + config.still_s
    cal, report = self_calibrate_gyros(
        config.calibration, streams, t_still_end, config.still_s, imu_calibrated=imu_calibrated
    )
    return dataclasses.replace(config, calibration=cal), report


class GyroSelfCalibrator(LiveSelfCalibration):
    """Live: :func:`fit_gyro_matrix` per sensor (as :func:`self_calibrate_gyros` for a
    file) on the samples that follow a calibration. Feed it
    the samples from ``preroll_s`` before the calibration on (the arm still in the pose:
    they give the magnetometer's noise). Every ``retry_every_s`` of upper-sensor time it fits
    each sensor not yet decided; a sensor is decided when its matrix is applied, or when
    its samples cover ``FIT_S`` after the pre-roll (the fit's window in a file too) — then
    :attr:`done`, :attr:`matrices` the applied ``gyro_matrix_*`` fields, :attr:`report`.

    The fits where the field is not uniform (the upper sensor against gravity, the forearm
    against the upper one through the elbow) need corrected accelerometer readings, as in
    a file: until :meth:`set_accel_correction` says what the accelerometer
    self-calibration found (nothing is a finding too), such a sensor waits for it, and its
    last try comes after it. A forearm whose field fit passes is decided at once: the
    elbow's second opinion (:func:`against_elbow`) is asked only if that finding is known
    by then (the accelerometers needed no correction, or it came first), so as not to keep
    the gyro uncorrected for the minutes the accelerometers' fit may take."""

    def __init__(
        self,
        calibration: BodyCalibration,
        *,
        preroll_s: float = 2.0,
        retry_every_s: float = 15.0,
        imu_calibrated: Collection[str] = (),
        limits: GyroScaleLimits | None = None,
    ) -> None:
        self.calibration = calibration
        self.preroll_s = preroll_s
        self.retry_every_s = retry_every_s
        self.limits = limits
        # The first try one retry interval after the pre-roll.
        self._buf = LiveFitBuffer(
            SENSORS, preroll_s=preroll_s, span_s=FIT_S, first_s=retry_every_s,
            retry_every_s=retry_every_s,
        )  # fmt: skip
        self.report = GyroSelfCalibrationReport()
        self.matrices: dict[str, Array] = {}
        self._open = {s for s in SENSORS if _needs_fit(calibration, s, imu_calibrated)}
        self._imu_calibrated = set(imu_calibrated)
        self.done = not self._open
        # Sensor → (A, b) of the accelerometer's correction; None: not known yet.
        self._accel: dict[str, tuple[Array, Array]] | None = None
        if all(calibration.accel_corrected(s) for s in SENSORS):
            self._accel = {
                s: (calibration.accel_matrix(s), calibration.accel_bias(s)) for s in SENSORS
            }
        self._waiting = False

    def push(self, sample: Any) -> None:
        if self._waiting:
            return  # the span is covered; the upper sensor waits for the accelerometers
        super().push(sample)

    def set_accel_correction(self, fits: dict[str, Any]) -> None:
        """The accelerometer self-calibration's applied fits (sensor → ``AccelFit``; empty:
        none needed). The buffered readings are corrected with them for the fits against
        gravity and the elbow."""
        known = dict(self._accel or {})
        for name, fit in fits.items():
            known[name] = (np.asarray(fit.matrix), np.asarray(fit.bias_m_s2))
        self._accel = known
        # A try now for the sensors that waited for it (the last one if the span is
        # covered), not at the next retry: samples may have stopped coming.
        if self._open and self._buf.t0 is not None:
            final, self._waiting = self._waiting, False
            self._attempt(final=final)

    def _attempt(self, final: bool) -> None:
        assert self._buf.t0 is not None
        t_still_end = self._buf.t0 + self.preroll_s
        still_s = 2 * self.preroll_s  # the pre-roll is the settled half of the rest
        known = self._accel is not None
        # Both sensors' samples (the forearm's fit against the elbow reads the upper's),
        # the accelerometers corrected once their finding is known.
        streams = {n: self._corrected(n, s) for n, s in self._buf.streams().items()}
        for name in [s for s in SENSORS if s in self._open]:  # the upper arm first
            bias = getattr(self.calibration, f"gyro_bias_{name}_rad_s")
            fit = fit_gyro_matrix(streams[name], bias, t_still_end, still_s, self.limits,
                                  about_fixed_point=name == "upper" and known)  # fmt: skip
            if name == "lower" and known:
                upper = (
                    self.matrices.get("gyro_matrix_upper")
                    if "gyro_matrix_upper" in self.matrices
                    else trusted_upper_matrix(
                        self.calibration, self.report.fits.get("upper"), self._imu_calibrated
                    )
                )
                fit = against_elbow(fit, streams, self.calibration, upper, t_still_end,
                                    still_s, self.limits)  # fmt: skip
            self.report.fits[name] = fit
            if fit.applied:
                self.matrices[f"gyro_matrix_{name}"] = fit.matrix
            else:
                self.matrices.pop(f"gyro_matrix_{name}", None)
            if final and not known and fit.reason.startswith("field not"):
                self._waiting = True  # its last try comes with the accelerometers' finding
            elif fit.applied or final:
                self._open.discard(name)
        if not self._open:
            self._buf.clear()
        self.done = not self._open

    def _corrected(self, name: str, s: SensorStream) -> SensorStream:
        if self._accel is None or name not in self._accel:
            return s
        a, b = self._accel[name]
        return SensorStream(s.t, (np.asarray(s.acc) - b) @ a.T, s.gyr, s.mag)
