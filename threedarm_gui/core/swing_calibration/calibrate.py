"""The library call: a swing calibration from a recording, with its quality report."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.sensor_clock import stream_on_upper_clock
from threedarm_gui.core.swing_calibration.elbow_refinement import (
    ElbowAxisLimits,
    ElbowAxisReport,
    refine_on_grid,
)
from threedarm_gui.core.swing_calibration.estimate import (
    LeverArmFit,
    StillStats,
    SwingAxis,
    axis_tilt_deg,
    fit_lever_arm,
    sensor_to_segment,
    still_stats,
    swing_axis,
)
from threedarm_gui.core.swing_calibration.joint_centre import (
    ClockOffset,
    FixedPointFit,
    JointCentreFit,
    fit_elbow_centre,
    fit_fixed_point,
    sensor_time_offset,
)
from threedarm_gui.core.swing_calibration.phases import (
    PhaseParams,
    SwingPhases,
    detect_phases,
    integrate_gyro,
)
from threedarm_gui.core.swing_calibration.quality import (
    QualityCheck,
    QualityLimits,
    QualityReport,
    at_least,
    at_most,
)
from threedarm_gui.core.swing_calibration.signals import (
    SENSORS,
    CalibrationError,
    CommonGrid,
    resample_streams,
)
from threedarm_gui.core.triad import triad_matrix

Array = NDArray[np.float64]

#: Samples dropped at both ends of the still pose (the smoothing reaches across the edge).
_GUARD_S = 0.15
#: Rest samples kept around the swing (they obey the model too: ω = 0, f = g·u).
_SWING_MARGIN_S = 0.2
_FIT_LEAD_IN_S = 0.5
#: Tracking after the swing's rest shorter than this is not worth an elbow-axis attempt.
_MIN_AFTER_S = 5.0
#: Where the sensors are asked to sit: this far from the elbow (upper) and from the wrist
#: (lower), the middle of 2–5 cm (pass it as ``sensor_to_joint_m``). The wrist cannot be
#: seen by two arm sensors, so the forearm length always uses it; the elbow can, from elbow
#: motion after the swing (``joint_centre``), which then replaces it for the upper arm.
SENSOR_TO_JOINT_M = 0.035
#: The joint-centre fit is used when its along-bone standard error is below this (m).
_MAX_CENTRE_STD_M = 0.01
#: The clock offset is kept in the calibration only when its standard error is at most
#: this (ms; 5 ms of offset cost about 0.3 cm at the wrist) and the lag is at most this
#: (s): two BLE links differ by tens of ms, not hundreds.
_MAX_CLOCK_STD_MS = 5.0
_MAX_CLOCK_OFFSET_S = 0.2


@dataclass(frozen=True)
class SensorEstimate:
    """What the swing says about one sensor (sensor axes unless named otherwise).

    ``r_gb_m``: the shoulder-to-sensor vector in GB at the still pose (≈ (0, 0, −d), its
    component along the swing axis unknown and 0); ``along_m``: its vertical part, the
    sensor's distance below the shoulder along the hanging arm.
    """

    still: StillStats
    axis: SwingAxis
    tilt_deg: float
    fit: LeverArmFit
    sensor_to_segment: Array
    r_gb_m: Array

    @property
    def along_m(self) -> float:
        return -float(self.still.up @ self.fit.r_m)


@dataclass
class SwingCalibrationResult:
    """Result of :func:`calibrate_swing`.

    ``calibration`` is ``None`` when a check refused it (``ok`` False; the reason is
    ``report.first_failure().message``). ``swapped``: the streams labelled upper and lower were
    exchanged (only with ``correct_swap=True``): the caller must exchange them as well.
    ``elbow_axis``: the heading refinement from elbow motion after the swing (None when the
    recording ends with the swing's rest); when it was accepted, ``calibration`` is the
    refined one and ``swing_calibration`` the swing's own.

    Lengths are joint to joint (shoulder–elbow centre, elbow centre–wrist). ``joint_centre``:
    the elbow centre seen from both sensors (None without elbow motion after the swing; the
    upper sensor is then taken to sit ``SENSOR_TO_JOINT_M`` above the elbow).
    ``upper_sensor_position_m`` (3,): the upper sensor relative to the shoulder, in the upper
    arm's segment axes; ``lower_sensor_position_m`` (3,): the lower sensor relative to the
    elbow centre, in the forearm's segment axes (the lever arms of each sensor about the
    joint its segment turns about). ``lower_time_offset_s``: how much later the lower sensor's
    time stamps are than the upper's (from the swing, where both read the same |ω|); the
    calibration keeps it only when the ``clock_offset`` check passes, else 0.
    """

    calibration: BodyCalibration | None
    report: QualityReport
    phases: SwingPhases | None
    sensors: dict[str, SensorEstimate] = field(default_factory=dict)
    swapped: bool = False
    estimated_upper_length_m: float = float("nan")
    estimated_lower_length_m: float = float("nan")
    elbow_axis: ElbowAxisReport | None = None
    swing_calibration: BodyCalibration | None = None
    joint_centre: JointCentreFit | None = None
    upper_sensor_position_m: Array = field(default_factory=lambda: np.full(3, np.nan))
    lower_sensor_position_m: Array = field(default_factory=lambda: np.full(3, np.nan))
    lower_time_offset_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.calibration is not None and self.report.ok

    @property
    def reason(self) -> str:
        """The first failure's advice, or an empty string."""
        first = self.report.first_failure()
        return first.message if first is not None else ""

    def raise_for_quality(self) -> BodyCalibration:
        """The calibration, or :class:`CalibrationError` with the first failed check's advice."""
        if self.calibration is None or not self.report.ok:
            raise CalibrationError(self.reason or "the swing calibration failed")
        return self.calibration


def _sensor_estimate(
    grid: CommonGrid, sensor: str, still: slice, swing: slice, side: str
) -> SensorEstimate:
    st = still_stats(
        grid.acc[sensor][still], grid.gyr[sensor][still], grid.mag[sensor][still], grid.dt
    )
    gyr = grid.gyr[sensor][swing] - st.gyro_bias_rad_s
    ax = swing_axis(gyr, grid.dt)
    usable = _usable_rows(grid, swing)
    fit = fit_lever_arm(grid.acc[sensor][swing], gyr, ax.axis, grid.dt, usable=usable)
    q = sensor_to_segment(st.up, ax.axis, side)
    return SensorEstimate(
        still=st,
        axis=ax,
        tilt_deg=axis_tilt_deg(st.up, ax.axis),
        fit=fit,
        sensor_to_segment=q,
        r_gb_m=qt.rotate(q, fit.r_m),
    )


def _usable_rows(grid: CommonGrid, rows: slice) -> NDArray[np.bool_]:
    """Rows of ``rows`` not within a smoothing window (0.1 s) of a radio gap."""
    ok = grid.usable(rows)
    n = max(1, round(0.1 / grid.dt))
    bad = np.convolve((~ok).astype(np.float64), np.ones(2 * n + 1), mode="same") > 0
    out: NDArray[np.bool_] = ~bad
    return out


def _q_enu_gb(est: dict[str, SensorEstimate]) -> tuple[Array, float]:
    """GB relative to ENU as the upper sensor's still-pose TRIAD sees it, and how much
    further east (rad, about ENU z) the forearm sensor's TRIAD puts it.

    Each magnetometer has its own hard iron, so each sees its own north; averaging the two
    would turn both sensors by half the difference. The tracker takes GB per sensor
    (``lower_heading_offset_rad``), as in the aligned mode.
    """
    per: dict[str, Array] = {}
    for name, e in est.items():
        try:
            r_enu_sensor = triad_matrix(e.still.up, e.still.mag_uT)
        except ValueError:
            continue  # no usable magnetometer: that sensor's heading stays arbitrary
        r_sensor_gb = qt.to_matrix(qt.conjugate(e.sensor_to_segment))
        per[name] = qt.from_matrix(r_enu_sensor @ r_sensor_gb)
    if not per:
        return qt.IDENTITY.copy(), 0.0
    q_u = per.get(UPPER, per.get(LOWER))
    assert q_u is not None
    if UPPER not in per or LOWER not in per:
        return q_u, 0.0
    d = qt.multiply(per[LOWER], qt.conjugate(q_u))  # ≈ a turn about ENU z
    offset = 2.0 * math.atan2(float(d[3]), float(d[0]))
    return q_u, math.remainder(offset, 2.0 * math.pi)


def _mag_norm_dip(st: StillStats) -> tuple[float, float]:
    n = float(np.linalg.norm(st.mag_uT))
    if not math.isfinite(n) or n == 0.0:
        return float("nan"), float("nan")
    return n, math.asin(max(-1.0, min(1.0, -float(st.mag_uT @ st.up) / n)))


def _still_checks(
    report: QualityReport, est: dict[str, SensorEstimate], lim: QualityLimits, phases: SwingPhases
) -> None:
    hold = f"let the arm hang still at your side for at least {lim.min_still_s:g} s before swinging"
    report.add(
        at_least(
            "still_pose_duration",
            phases.still_duration_s,
            lim.min_still_s,
            "s",
            f"The arm did not stay still long enough before the swing "
            f"({phases.still_duration_s:.1f} s; did you move?): " + hold + ".",
        )
    )
    spread = max(e.still.spread_deg for e in est.values())
    rms = max(e.still.gyro_rms_rad_s for e in est.values())
    moved = max(spread / lim.still_max_spread_deg, rms / lim.still_max_gyro_rms_rad_s)
    report.add(
        at_most(
            "still_pose_steady",
            spread,
            lim.still_max_spread_deg,
            "deg",
            f"You moved during the still pose (the arm's tilt wandered by {spread:.1f}°, "
            f"rotation rate {math.degrees(rms):.1f}°/s): {hold}, without swaying.",
        )
        if moved <= 1.0
        else QualityCheck(
            "still_pose_steady",
            False,
            spread,
            lim.still_max_spread_deg,
            "deg",
            f"You moved during the still pose (the arm's tilt wandered by {spread:.1f}°, "
            f"rotation rate {math.degrees(rms):.1f}°/s): {hold}, without swaying.",
        )
    )


def _swing_checks(
    report: QualityReport,
    est: dict[str, SensorEstimate],
    lim: QualityLimits,
    phases: SwingPhases,
    rate_mismatch: float,
    bend_deg: float,
) -> None:
    up = est[UPPER]
    amp = up.axis.amplitude_deg
    report.add(
        at_least(
            "swing_amplitude",
            amp,
            lim.min_amplitude_deg,
            "deg",
            f"The swing was too small ({amp:.0f}°): swing the straight arm out to the side "
            "up to about shoulder height (60–90°) and back down.",
        )
    )
    peak = max(e.axis.peak_rate_rad_s for e in est.values())
    report.add(
        at_most(
            "swing_speed",
            peak,
            lim.max_peak_rate_rad_s,
            "rad/s",
            f"The swing was too fast ({math.degrees(peak):.0f}°/s): swing more slowly, taking "
            "about two to four seconds out and back.",
        )
    )
    report.add(
        at_least(
            "swing_duration",
            phases.swing_duration_s,
            lim.min_swing_duration_s,
            "s",
            f"The swing was too quick ({phases.swing_duration_s:.1f} s): swing more slowly, "
            "taking about two to four seconds out and back.",
        )
    )
    tilt = max(e.tilt_deg for e in est.values())
    wobble = max(e.axis.wobble_deg for e in est.values())
    why = (
        "the swing leant forward or backward"
        if tilt >= wobble
        else "the arm did not stay in one plane"
    )
    report.add(
        at_most(
            "swing_plane",
            max(tilt, wobble),
            lim.max_plane_deviation_deg,
            "deg",
            f"The swing was not in the coronal plane ({why}, {max(tilt, wobble):.0f}°): swing "
            "straight out to the side, in line with your shoulders, and back along the same "
            "path.",
        )
    )
    # A straight rigid arm: both sensors see the same swing axis at the same angle to the
    # vertical, and their relative orientation does not change (``_swing_bend_deg``). Where
    # the sensors sit does not enter (the lever arms may point anywhere).
    axis_mismatch = abs(
        math.degrees(math.asin(float(np.clip(est[UPPER].axis.axis @ est[UPPER].still.up, -1, 1))))
        - math.degrees(math.asin(float(np.clip(est[LOWER].axis.axis @ est[LOWER].still.up, -1, 1))))
    )
    bent = max(axis_mismatch, bend_deg)
    report.add(
        at_most(
            "elbow_straight",
            bent,
            lim.max_elbow_angle_deg,
            "deg",
            f"The elbow was bent during the swing (the forearm was {bent:.0f}° off the upper "
            "arm's line): keep the whole arm straight, elbow locked, from the still pose to "
            "the end of the swing.",
        )
    )
    report.add(
        at_most(
            "elbow_steady",
            rate_mismatch,
            lim.max_rate_mismatch,
            "",
            f"The forearm turned differently from the upper arm during the swing (rates differ "
            f"by {100 * rate_mismatch:.0f}%): keep the elbow straight and the wrist relaxed "
            "while swinging.",
        )
    )


def _swing_bend_deg(grid: CommonGrid, est: dict[str, SensorEstimate], swing: slice) -> float:
    """Largest change (deg) of the two sensors' relative orientation over the swing, about
    axes across the swing axis (the elbow flexing or twisting; a gyro scale error only turns
    about the swing axis itself).

    With Q_U(t), Q_L(t) each sensor's rotation since the fit window's start (integrated,
    bias-corrected gyros) and M the lower → upper sensor rotation at the start (TRIAD of the
    up directions and the swing axes), a rigid arm gives Q_L = Mᵀ Q_U M; the error rotation
    E = (Mᵀ Q_U M)ᵀ Q_L is measured without its component along the swing axis.
    """

    def frame(up: Array, axis: Array) -> Array:
        x = axis - (axis @ up) * up
        x = x / np.linalg.norm(x)
        return np.stack([up, x, np.cross(up, x)], axis=1)

    u, lo = est[UPPER], est[LOWER]
    m = frame(u.still.up, u.axis.axis) @ frame(lo.still.up, lo.axis.axis).T
    q_u = integrate_gyro(grid.gyr[UPPER][swing] - u.still.gyro_bias_rad_s, grid.dt)
    q_l = integrate_gyro(grid.gyr[LOWER][swing] - lo.still.gyro_bias_rad_s, grid.dt)
    qm = qt.from_matrix(m)
    pred = qt.multiply(qt.multiply(qt.conjugate(qm), q_u), qm)
    rotvec = qt.to_rotvec(qt.multiply(qt.conjugate(pred), q_l))
    a = lo.axis.axis
    across = rotvec - np.outer(rotvec @ a, a)
    return float(np.degrees(np.max(np.linalg.norm(across, axis=1))))


@dataclass(frozen=True)
class _Windows:
    """Grid slices of the still pose (guarded at both ends) and of the lever-arm fit."""

    still: slice
    swing: slice


def _fit_windows(grid: CommonGrid, phases: SwingPhases) -> _Windows:
    """The still-pose samples (minus a guard at each end) and the fit's samples: from half
    a second before the swing (rest samples pin the bias and gravity) to just after it."""
    guard = round(_GUARD_S / grid.dt)
    i0, i1 = grid.index(phases.t_still_start), grid.index(phases.t_still_end)
    still = slice(i0 + guard if i1 - i0 > 4 * guard else i0, max(i1 - guard, i0 + 1) + 1)
    margin = round(_SWING_MARGIN_S / grid.dt)
    lead_in = round(_FIT_LEAD_IN_S / grid.dt)
    swing = slice(
        max(still.start, still.stop - lead_in),
        min(grid.index(phases.t_swing_end) + margin, len(grid.t)),
    )
    return _Windows(still, swing)


def _rate_mismatch(grid: CommonGrid, est: dict[str, SensorEstimate], swing: slice) -> float:
    """RMS(|ω_L| − |ω_U|) / RMS|ω_U| over the fit window (bias-corrected): 0 for a rigid arm."""
    ok = _usable_rows(grid, swing)
    w_u = np.linalg.norm(grid.gyr[UPPER][swing] - est[UPPER].still.gyro_bias_rad_s, axis=1)[ok]
    w_l = np.linalg.norm(grid.gyr[LOWER][swing] - est[LOWER].still.gyro_bias_rad_s, axis=1)[ok]
    return float(np.sqrt(np.mean((w_l - w_u) ** 2) / max(np.mean(w_u**2), 1e-12)))


def _swapped_warning(r_u: float, r_l: float) -> QualityCheck:
    return QualityCheck(
        "sensors_order",
        True,
        r_u - r_l,
        0.0,
        "m",
        "The sensor labelled upper was on the forearm; the two were exchanged.",
        "warning",
    )


def _order_check(r_u: float, r_l: float) -> QualityCheck:
    return at_most(
        "sensors_order",
        r_u - r_l,
        0.0,
        "m",
        f"The sensors are swapped: the one labelled 'upper' travels on the larger radius "
        f"({100 * r_u:.0f} cm vs {100 * r_l:.0f} cm). Put the upper sensor near the elbow "
        "and the lower one near the wrist (or exchange their labels) and calibrate again.",
    )


@dataclass(frozen=True)
class _Lengths:
    """The joint-to-joint length estimates and the lengths used (given ones win), m, with
    the estimates' standard errors; ``centre_used`` / ``shoulder_used``: the elbow centre /
    the shoulder came from the motion (``joint_centre``), not from the placement rule."""

    estimated_upper: float
    estimated_lower: float
    upper: float
    lower: float
    std_upper: float
    std_lower: float
    centre_used: bool
    shoulder_used: bool


def _along_std(up: Array, std: Array) -> float:
    return float(np.sqrt(np.sum((up * std) ** 2)))


@dataclass(frozen=True)
class _JointFits:
    """The elbow centre seen from both sensors and the shoulder seen from the upper one."""

    centre: JointCentreFit | None
    shoulder: FixedPointFit | None


def _joint_fits(
    grid: CommonGrid, phases: SwingPhases, est: dict[str, SensorEstimate]
) -> _JointFits:
    """Elbow centre from the motion after the swing's rest; shoulder from the swing and
    everything after it (None: too little motion)."""
    bias = {s: est[s].still.gyro_bias_rad_s for s in SENSORS}
    centre = shoulder = None
    try:
        if grid.t[-1] - phases.t_rest_end >= _MIN_AFTER_S:
            after = slice(grid.index(phases.t_rest_end), len(grid.t))
            centre = fit_elbow_centre(grid, after, bias)
        start = max(0, grid.index(phases.t_swing_start) - round(_FIT_LEAD_IN_S / grid.dt))
        shoulder = fit_fixed_point(
            grid, UPPER, slice(start, len(grid.t)), bias[UPPER], est[UPPER].still.gravity_m_s2
        )
    except (np.linalg.LinAlgError, ValueError):
        pass
    return _JointFits(centre, shoulder)


def _lengths(
    est: dict[str, SensorEstimate],
    fits: _JointFits,
    upper_length_m: float | None,
    lower_length_m: float | None,
    sensor_to_joint_m: float,
) -> _Lengths:
    """Shoulder → elbow centre = the upper sensor's distance below the shoulder (from the
    fixed-point fit, else the swing's lever arm) + the elbow centre's distance below that
    sensor (from the elbow-centre fit, else ``sensor_to_joint_m``); elbow centre → wrist =
    the lower sensor's distance below the elbow centre (elbow-centre fit, else the swing's
    lever arm less the upper length) + ``sensor_to_joint_m`` (the wrist is not observable).
    All distances are taken along the vertical of the still pose (the hanging arm's line)."""
    up_u, up_l = est[UPPER].still.up, est[LOWER].still.up
    swing_std = max(est[UPPER].fit.radius_std_m, est[LOWER].fit.radius_std_m)
    c, sh = fits.centre, fits.shoulder
    shoulder_used = sh is not None and _along_std(up_u, sh.std_m) <= _MAX_CENTRE_STD_M
    if sh is not None and shoulder_used:
        below_shoulder, std_s = float(up_u @ sh.o_m), _along_std(up_u, sh.std_m)
    else:
        below_shoulder, std_s = est[UPPER].along_m, swing_std
    centre_used = c is not None and _along_std(up_u, c.std_upper_m) <= _MAX_CENTRE_STD_M
    if c is not None and centre_used:
        est_upper = below_shoulder - float(up_u @ c.o_upper_m)
        est_lower = float(up_l @ c.o_lower_m) + sensor_to_joint_m
        std_u = math.hypot(std_s, _along_std(up_u, c.std_upper_m))
        std_l = _along_std(up_l, c.std_lower_m)
    else:
        est_upper = below_shoulder + sensor_to_joint_m
        est_lower = est[LOWER].along_m - est_upper + sensor_to_joint_m
        std_u, std_l = std_s, math.hypot(std_s, swing_std)
    return _Lengths(
        est_upper,
        est_lower,
        est_upper if upper_length_m is None else float(upper_length_m),
        est_lower if lower_length_m is None else float(lower_length_m),
        std_u,
        std_l,
        centre_used,
        shoulder_used,
    )


def _sensor_positions(
    est: dict[str, SensorEstimate], fits: _JointFits, lengths: _Lengths, sensor_to_joint_m: float
) -> tuple[Array, Array]:
    """Upper sensor relative to the shoulder (upper-arm axes) and lower sensor relative to
    the elbow centre (forearm axes), m. Without the fits: the swing's lever arm (its part
    along the swing axis unseen, 0) and a sensor on the forearm's axis."""
    u, lo = est[UPPER], est[LOWER]
    sh, c = fits.shoulder, fits.centre
    r_u = -sh.o_m if sh is not None and lengths.shoulder_used else u.fit.r_m
    if c is not None and lengths.centre_used:
        p_l = qt.rotate(lo.sensor_to_segment, -c.o_lower_m)
    else:
        p_l = np.array([0.0, 0.0, -(lengths.estimated_lower - sensor_to_joint_m)])
    return qt.rotate(u.sensor_to_segment, r_u), p_l


def _length_checks(
    report: QualityReport,
    est: dict[str, SensorEstimate],
    lim: QualityLimits,
    lengths: _Lengths,
    upper_length_m: float | None,
    lower_length_m: float | None,
) -> None:
    """Plausible lengths, the fit's residual and precision, agreement with given lengths."""
    lo, hi = lim.length_range_m
    for name, value in (("upper", lengths.upper), ("lower", lengths.lower)):
        inside = lo <= value <= hi
        report.add(
            QualityCheck(
                f"{name}_length_plausible",
                inside,
                value,
                hi if value > hi else lo,
                "m",
                f"The {name} arm length came out as {100 * value:.1f} cm, outside "
                f"{100 * lo:.0f}–{100 * hi:.0f} cm: check that the sensors sit near the elbow "
                "and near the wrist, keep the arm straight, and swing again (or give the "
                "measured lengths).",
            )
        )
    rel = max(e.fit.relative_residual for e in est.values())
    report.add(
        at_most(
            "fit_residual",
            rel,
            lim.max_relative_residual,
            "",
            f"The swing does not fit a straight arm turning about the shoulder (residual "
            f"{100 * rel:.0f}% of the signal): keep the shoulder and trunk still, strap the "
            "sensors firmly, and swing again.",
        )
    )
    if upper_length_m is None or lower_length_m is None:
        std = max(lengths.std_upper, lengths.std_lower)
        report.add(
            at_most(
                "length_precision",
                std,
                lim.max_length_std_m,
                "m",
                f"The lengths are not determined well enough (±{100 * std:.1f} cm): swing a "
                "bit faster and higher, then move the arm freely (shoulder and elbow) for a "
                "minute, or give the measured lengths.",
            )
        )
    for name, given, estimate in (
        ("upper", upper_length_m, lengths.estimated_upper),
        ("lower", lower_length_m, lengths.estimated_lower),
    ):
        if given is not None:
            report.add(
                at_most(
                    f"{name}_length_agrees",
                    abs(float(given) - estimate),
                    lim.max_given_length_difference_m,
                    "m",
                    f"The given {name} arm length ({100 * float(given):.1f} cm) differs from "
                    f"the swing's estimate ({100 * estimate:.1f} cm): check the measurement.",
                    severity="warning",
                )
            )


def _body_calibration(
    est: dict[str, SensorEstimate], lengths: _Lengths, side: str
) -> BodyCalibration:
    """The calibration from both sensors' estimates and the lengths used."""
    norm_u, dip_u = _mag_norm_dip(est[UPPER].still)
    norm_l, dip_l = _mag_norm_dip(est[LOWER].still)
    q_enu_gb, lower_offset = _q_enu_gb(est)
    return BodyCalibration(
        q_enu_gb=q_enu_gb,
        upper_sensor_to_segment=est[UPPER].sensor_to_segment,
        lower_sensor_to_segment=est[LOWER].sensor_to_segment,
        upper_length_m=lengths.upper,
        lower_length_m=lengths.lower,
        side=side,
        gyro_bias_upper_rad_s=est[UPPER].still.gyro_bias_rad_s,
        gyro_bias_lower_rad_s=est[LOWER].still.gyro_bias_rad_s,
        method="swing",
        mag_norm_upper_uT=norm_u,
        mag_norm_lower_uT=norm_l,
        mag_dip_upper_rad=dip_u,
        mag_dip_lower_rad=dip_l,
        lower_heading_offset_rad=lower_offset,
        still_force_upper_m_s2=est[UPPER].still.up * est[UPPER].still.gravity_m_s2,
        still_field_upper_uT=est[UPPER].still.mag_uT,
        still_force_lower_m_s2=est[LOWER].still.up * est[LOWER].still.gravity_m_s2,
        still_field_lower_uT=est[LOWER].still.mag_uT,
    )


def _with_field_spread(
    calibration: BodyCalibration, streams: dict[str, SensorStream], t_still: Array
) -> BodyCalibration:
    """``calibration`` with each sensor's field-norm and dip spread in the still pose (the
    tracker's field gates once the hard iron is known, as in the aligned mode), from the raw
    samples at the still pose's times ``t_still`` (s): the grid's interpolation would smooth
    the noise and tighten the gates. A sensor whose raw samples there are not still keeps
    the fixed gates."""
    from threedarm_gui.core.still_pose import StillPoseError
    from threedarm_gui.core.still_pose import still_stats as raw_still_stats

    spread: dict[str, Any] = {}
    for name in SENSORS:
        try:
            st = raw_still_stats(streams[name], float(t_still[0]), float(t_still[-1]), name)
        except StillPoseError:
            continue
        spread[f"mag_norm_std_{name}_uT"] = st.mag_norm_std_uT
        spread[f"mag_dip_std_{name}_rad"] = st.mag_dip_std_rad
    return dataclasses.replace(calibration, **spread) if spread else calibration


def _refine_heading(
    report: QualityReport,
    calibration: BodyCalibration,
    grid: CommonGrid,
    phases: SwingPhases,
    elbow_limits: ElbowAxisLimits | None,
    phase_params: PhaseParams | None,
) -> tuple[BodyCalibration, ElbowAxisReport]:
    """The heading refined from the elbow motion after the swing's rest (a warning if not)."""
    refined, elbow = refine_on_grid(
        calibration, grid, phases.t_rest_end, elbow_limits, phase_params
    )
    report.add(
        QualityCheck(
            "elbow_axis_heading",
            elbow.ok,
            elbow.heading_correction_deg,
            elbow.heading_std_deg,
            "deg",
            elbow.reason or "The heading was refined from the elbow's flexion axis.",
            "warning",
        )
    )
    return refined, elbow


def _clock_offset(grid: CommonGrid, phases: SwingPhases) -> ClockOffset:
    """The lower sensor's clock offset from the swing (gyro biases from the still pose)."""
    still = slice(grid.index(phases.t_still_start), grid.index(phases.t_still_end) + 1)
    bias = {k: np.mean(grid.gyr[k][still], axis=0) for k in SENSORS}
    swing_rows = slice(grid.index(phases.t_swing_start), grid.index(phases.t_swing_end))
    return sensor_time_offset(grid, swing_rows, bias)


def _clock_check(clock: ClockOffset) -> QualityCheck:
    """A warning when the sensors' clock offset is not clear from the swing (it is then
    not removed: the calibration keeps 0)."""
    ok = (
        clock.interior
        and abs(clock.offset_s) <= _MAX_CLOCK_OFFSET_S
        and bool(1000.0 * clock.std_s <= _MAX_CLOCK_STD_MS)
    )
    return QualityCheck(
        "clock_offset",
        ok,
        1000.0 * clock.std_s,
        _MAX_CLOCK_STD_MS,
        "ms",
        (
            f"The forearm sensor's clock is {1000.0 * clock.offset_s:.0f} ms behind the "
            "upper's; the tracker removes it."
            if ok
            else f"The two sensors' clock offset ({1000.0 * clock.offset_s:.0f} ms) could not be "
            "told from the swing precisely enough: it is not removed (about 2 cm of wrist "
            "error if the sensors' time stamps differ by 40 ms)."
        ),
        "warning",
    )


def _centre_check(
    centre: JointCentreFit | None, lengths: _Lengths, sensor_to_joint_m: float
) -> QualityCheck:
    """A warning when the elbow centre could not be found from elbow motion."""
    if lengths.centre_used:
        return QualityCheck("elbow_centre", True, 0.0, _MAX_CENTRE_STD_M, "m", "")
    why = "no elbow motion after the swing" if centre is None else "too little elbow motion"
    return QualityCheck(
        "elbow_centre",
        False,
        float("nan"),
        _MAX_CENTRE_STD_M,
        "m",
        f"The elbow's centre was not found ({why}): the upper arm length assumes the upper "
        f"sensor sits {100 * sensor_to_joint_m:.1f} cm above the elbow. After the swing, bend "
        "and straighten the elbow and turn the forearm a few times to measure it.",
        "warning",
    )


def _short_still_check(phases: SwingPhases, lim: QualityLimits) -> QualityCheck:
    return at_least(
        "still_pose_duration",
        phases.still_duration_s,
        lim.min_still_s,
        "s",
        "The still pose before the swing was too short: let the arm hang still at "
        f"your side for at least {lim.min_still_s:g} s before swinging.",
    )


def _failed(name: str, exc: Exception) -> QualityCheck:
    return QualityCheck(name, False, float("nan"), float("nan"), "", str(exc))


def calibrate_swing(
    streams: dict[str, SensorStream],
    *,
    upper_length_m: float | None = None,
    lower_length_m: float | None = None,
    side: str = "right",
    correct_swap: bool = False,
    limits: QualityLimits | None = None,
    phase_params: PhaseParams | None = None,
    refine_heading: bool = True,
    elbow_limits: ElbowAxisLimits | None = None,
    sensor_to_joint_m: float = 0.0,
) -> SwingCalibrationResult:
    """Sensor-to-segment rotations, GB frame and lengths from a still pose and one swing.

    ``streams``: the recording (``upper`` and ``lower`` :class:`SensorStream`), starting with
    the arm hanging still, then one swing of the straight arm out to the side and back, then
    still again. Lengths (m) given by the caller are used as they are; missing ones are
    estimated. ``side``: "right" or "left". ``correct_swap``: if the sensor labelled upper
    is on the forearm, exchange them (``result.swapped``) instead of refusing.
    ``refine_heading``: when the recording goes on after the swing's rest, correct the
    heading (which a swing plane turned about the vertical leaves wrong) from the elbow's
    flexion axis (:func:`refine_with_elbow_axis`); not enough elbow motion only adds a
    warning (``elbow_axis_heading``) and keeps the swing's calibration.
    ``sensor_to_joint_m``: how far from the wrist the lower sensor sits (and the upper sensor
    from the elbow when no elbow motion follows the swing): 0 for sensors on the joints (the
    ideal simulator), ``SENSOR_TO_JOINT_M`` for sensors strapped as instructed.

    Stages: phases → fit windows → per-sensor estimates → still and swing checks → sensor
    order (with the optional exchange) → joint centres → lengths and their checks →
    calibration → heading refinement.

    Never raises for a bad execution: the result's ``report`` says what went wrong and
    ``calibration`` is ``None``. Raises :class:`CalibrationError` only when the input cannot
    be used at all (a sensor missing, no overlap). Use ``result.raise_for_quality()`` to get
    an exception with the first failed check's advice.
    """
    if side not in ("right", "left"):
        raise CalibrationError(f"side must be 'right' or 'left', got {side!r}")
    lim = limits or QualityLimits()
    given = streams
    grid = resample_streams(streams)
    report = QualityReport()
    try:
        phases = detect_phases(grid, phase_params or PhaseParams())
        # Everything after compares the sensors sample by sample: on one clock first.
        clock = _clock_offset(grid, phases)
        clock_check = _clock_check(clock)
        if clock_check.passed and clock.offset_s != 0.0:
            shifted = stream_on_upper_clock(streams[LOWER], clock.offset_s)
            streams = {**streams, LOWER: shifted}
            grid = resample_streams(streams)
            phases = detect_phases(grid, phase_params or PhaseParams())
    except CalibrationError as exc:
        report.add(_failed("phases", exc))
        return SwingCalibrationResult(None, report, None)
    win = _fit_windows(grid, phases)
    if win.still.stop - win.still.start < 10:
        report.add(_short_still_check(phases, lim))
        return SwingCalibrationResult(None, report, phases)
    try:
        est = {s: _sensor_estimate(grid, s, win.still, win.swing, side) for s in SENSORS}
    except (CalibrationError, np.linalg.LinAlgError) as exc:
        report.add(_failed("estimation", exc))
        return SwingCalibrationResult(None, report, phases)

    _still_checks(report, est, lim, phases)
    bend = _swing_bend_deg(grid, est, win.swing)
    _swing_checks(report, est, lim, phases, _rate_mismatch(grid, est, win.swing), bend)

    r_u, r_l = est[UPPER].fit.radius_m, est[LOWER].fit.radius_m
    if r_u > r_l and correct_swap:
        again = calibrate_swing(
            {UPPER: given[LOWER], LOWER: given[UPPER]},
            upper_length_m=upper_length_m,
            lower_length_m=lower_length_m,
            side=side,
            correct_swap=False,
            limits=lim,
            phase_params=phase_params,
            refine_heading=refine_heading,
            elbow_limits=elbow_limits,
            sensor_to_joint_m=sensor_to_joint_m,
        )
        again.swapped = True
        again.report.checks.insert(0, _swapped_warning(r_u, r_l))
        return again
    report.add(_order_check(r_u, r_l))

    fits = _joint_fits(grid, phases, est)
    lengths = _lengths(est, fits, upper_length_m, lower_length_m, sensor_to_joint_m)
    _length_checks(report, est, lim, lengths, upper_length_m, lower_length_m)
    report.add(_centre_check(fits.centre, lengths, sensor_to_joint_m))
    pos_u, pos_l = _sensor_positions(est, fits, lengths, sensor_to_joint_m)
    report.add(clock_check)

    calibration = _body_calibration(est, lengths, side) if report.ok else None
    if calibration is not None:
        calibration = _with_field_spread(calibration, streams, grid.t[win.still])
    if calibration is not None and clock_check.passed:
        calibration = dataclasses.replace(calibration, lower_time_offset_s=clock.offset_s)
    swing_only = calibration
    elbow: ElbowAxisReport | None = None
    if (
        calibration is not None
        and refine_heading
        and grid.t[-1] - phases.t_rest_end >= _MIN_AFTER_S
    ):
        calibration, elbow = _refine_heading(
            report, calibration, grid, phases, elbow_limits, phase_params
        )
    return SwingCalibrationResult(
        calibration,
        report,
        phases,
        sensors=est,
        swapped=False,
        estimated_upper_length_m=lengths.estimated_upper,
        estimated_lower_length_m=lengths.estimated_lower,
        elbow_axis=elbow,
        swing_calibration=swing_only,
        joint_centre=fits.centre,
        upper_sensor_position_m=pos_u,
        lower_sensor_position_m=pos_l,
        lower_time_offset_s=clock.offset_s,
    )
