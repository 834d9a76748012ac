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
from threedarm_gui.core.gyro_gravity_fit import fit_from_gravity
from threedarm_gui.core.live_fit_buffer import LiveFitBuffer, LiveSelfCalibration
from threedarm_gui.core.samples import SensorStream

Array = NDArray[np.float64]

SENSORS = ("upper", "lower")
#: Seconds after the still pose the fit looks at.
FIT_S = 300.0
#: The 1 % point of χ² with 9 degrees of freedom.
CHI2_9_P01 = 21.666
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
    #: What the rotation was measured against: ``"field"`` (the magnetometer) or
    #: ``"gravity"`` (:mod:`~threedarm_gui.core.gyro_gravity_fit`, where the field was not
    #: uniform); for ``"gravity"`` also the fixed point in sensor axes (m) and why the
    #: field was not used.
    reference: str = "field"
    point_m: Array | None = None
    field_reason: str = ""
    residual_rms_m_s2: float = float("nan")
    noise_rms_m_s2: float = float("nan")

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
        if self.reference == "gravity":
            d["residual_rms_m_s2"] = _finite(self.residual_rms_m_s2)
            d["noise_rms_m_s2"] = _finite(self.noise_rms_m_s2)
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
    fit = GyroScaleFit(
        matrix=g.matrix, std=g.std, windows=g.windows,
        field_norm_std_ut=field_fit.field_norm_std_ut, noise_ut=field_fit.noise_ut,
        reference="gravity", point_m=g.point_m, field_reason=field_fit.reason,
        residual_rms_m_s2=g.residual_rms_m_s2, noise_rms_m_s2=g.noise_rms_m_s2,
    )  # fmt: skip
    z = (g.matrix - np.eye(3)) / np.hypot(g.std, MODEL_ERROR)
    fit.chi2 = float(np.sum(z**2))
    if g.reason:
        fit.reason = g.reason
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

    The upper sensor's fit against gravity (where the field is not uniform) needs corrected
    accelerometer readings, as in a file: until :meth:`set_accel_correction` says what the
    accelerometer self-calibration found (nothing is a finding too), the upper sensor waits
    for it instead of being fitted against gravity, and its last try comes after it."""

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
        none needed). The buffered readings are corrected with them for the gravity fit."""
        known = dict(self._accel or {})
        for name, fit in fits.items():
            known[name] = (np.asarray(fit.matrix), np.asarray(fit.bias_m_s2))
        self._accel = known
        if self._waiting:
            self._waiting = False
            self._attempt(final=True)

    def _attempt(self, final: bool) -> None:
        assert self._buf.t0 is not None
        t_still_end = self._buf.t0 + self.preroll_s
        for name, stream in self._buf.streams(sorted(self._open)).items():
            bias = getattr(self.calibration, f"gyro_bias_{name}_rad_s")
            gravity = name == "upper" and self._accel is not None
            if gravity and self._accel is not None and name in self._accel:
                a, b = self._accel[name]
                stream = SensorStream(stream.t, (np.asarray(stream.acc) - b) @ a.T,
                                      stream.gyr, stream.mag)  # fmt: skip
            # The pre-roll is the rest: the fit's noise window is the settled half of a
            # still pose twice as long.
            fit = fit_gyro_matrix(stream, bias, t_still_end, 2 * self.preroll_s, self.limits,
                                  about_fixed_point=gravity)  # fmt: skip
            self.report.fits[name] = fit
            if fit.applied:
                self.matrices[f"gyro_matrix_{name}"] = fit.matrix
            waits = name == "upper" and not gravity and fit.reason.startswith("field not")
            if final and waits:
                self._waiting = True  # its last try comes with the accelerometers' finding
            elif fit.applied or final:
                self._open.discard(name)
                self._buf.rows[name] = []
        self.done = not self._open
