"""The wizard's calibration outcome (no Qt): compute it from the recorded still pose (and
swing), and say it in plain words with a score.

Three ways to a ``BodyCalibration``:

* aligned mounting: the still pose alone (``core.still_pose.align_from_still_pose``);
* any orientation: still pose + swing (``core.swing_calibration.calibrate_swing``);
* a previous calibration of the same subject and mounting: its sensor-to-segment rotations
  and lengths, with the GB heading and gyro biases taken again from today's still pose.

Every outcome carries the quality checks (``QualityCheck``: measured, limit, advice), a
0–100 score (the weakest check decides: passing checks score 60–100 by their margin,
failing ones below 50) and, when refused, the first failed check's advice.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.accel_self_calibration import AccelFit, with_accel_fits
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.calibration_session.report_json import checks_to_json, finite_or_none
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.still_pose import (
    STILL_ACC_STD_M_S2,
    STILL_GYRO_STD_RAD_S,
    StillPoseError,
    align_from_still_pose,
    heading_and_tilt,
    still_stats,
)
from threedarm_gui.core.swing_calibration import QualityCheck, QualityReport, calibrate_swing
from threedarm_gui.core.swing_calibration.signals import angle_between_vectors_deg

#: Aligned mounting: a sensor whose z axis is further than this from "up" (deg) in the
#: still pose is not strapped aligned with its segment.
MAX_ALIGNED_TILT_DEG = 20.0

#: Plain-words names of the checks (the library's names are for programmers).
CHECK_TITLES: dict[str, str] = {
    "still_pose_duration": "Still pose long enough",
    "still_pose_steady": "Arm still during the still pose",
    "swing_amplitude": "Swing high enough",
    "swing_speed": "Swing not too fast",
    "swing_duration": "Swing not too quick",
    "swing_plane": "Swing in the side (coronal) plane",
    "elbow_straight": "Elbow straight",
    "elbow_steady": "Forearm moved with the upper arm",
    "sensors_order": "Sensors on the right segments",
    "upper_length_plausible": "Upper arm length plausible",
    "lower_length_plausible": "Forearm length plausible",
    "fit_residual": "Swing fits a straight arm",
    "length_precision": "Lengths well determined",
    "upper_length_agrees": "Given upper arm length agrees",
    "lower_length_agrees": "Given forearm length agrees",
    "upper_sensor_aligned": "Upper sensor aligned with the arm",
    "lower_sensor_aligned": "Forearm sensor aligned with the forearm",
    "phases": "Still pose and swing found",
    "estimation": "Calibration computed",
}


#: A swing's lengths found again: the calibration (with the gyro matrices found so far)
#: and the accelerometer corrections found so far in, the calibration with the new lengths
#: and a JSON report out.
LengthsAgain = Callable[
    [BodyCalibration, dict[str, AccelFit]], tuple[BodyCalibration, dict[str, Any]]
]


@dataclass
class Outcome:
    """What the result page shows and the sidecar keeps.

    ``method``: ``aligned`` | ``swing`` | ``previous``; ``mounting``: ``aligned`` | ``any``;
    ``estimated_*_length_m``: the swing's estimates (NaN when not estimated).
    ``lengths_again``: for a swing, its lengths found again on corrected readings: called
    with the calibration (its gyro matrices) and the accelerometer corrections found since,
    it returns the calibration with the new lengths and a report
    (:func:`~threedarm_gui.core.tracking_setup.lever_arms_again` on the swing's recording
    with the accelerometers corrected; in a file the swing already sees them corrected).
    """

    method: str
    mounting: str
    report: QualityReport
    calibration: BodyCalibration | None = None
    estimated_upper_length_m: float = math.nan
    estimated_lower_length_m: float = math.nan
    notes: list[str] = field(default_factory=list)
    lengths_again: LengthsAgain | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.calibration is not None and self.report.ok

    @property
    def first_failure(self) -> QualityCheck | None:
        return self.report.first_failure()

    @property
    def advice(self) -> str:
        """What to do differently (the first failed check's message), or ""."""
        f = self.first_failure
        return f.message if f is not None else ""

    @property
    def score(self) -> int:
        return calibration_score(self.report)

    def to_json(self) -> dict[str, Any]:
        """The quality report for the sidecar (next to the calibration)."""
        return {
            "method": self.method,
            "mounting": self.mounting,
            "score": self.score,
            "ok": self.ok,
            "advice": self.advice,
            "estimated_upper_length_m": finite_or_none(self.estimated_upper_length_m),
            "estimated_lower_length_m": finite_or_none(self.estimated_lower_length_m),
            "checks": checks_to_json(self.report),
        }


def check_score(c: QualityCheck) -> float:
    """0–100 for one check: 60–100 when passed (by the margin to the limit), 0–50 failed."""
    m, lim = c.measured, c.limit
    if not (math.isfinite(m) and math.isfinite(lim)) or lim == 0.0:
        return 100.0 if c.passed else 0.0
    # Relative margin: positive inside the limit. Checks of the "at most" kind have
    # measured ≤ limit when passing; "at least" ones measured ≥ limit.
    at_most = (m <= lim) == c.passed
    margin = (lim - m) / abs(lim) if at_most else (m - lim) / abs(lim)
    if c.passed:
        return 60.0 + 40.0 * min(1.0, max(0.0, margin) / 0.5)
    return 50.0 * max(0.0, 1.0 + margin)  # margin < 0: how far beyond the limit


def calibration_score(report: QualityReport) -> int:
    """The weakest error check's score (failed warnings cost 10 points), 0–100."""
    errors = [check_score(c) for c in report.checks if c.severity == "error"]
    score = min(errors) if errors else 0.0
    score -= 10.0 * sum(1 for c in report.checks if c.severity != "error" and not c.passed)
    return round(max(0.0, min(100.0, score)))


#: Checks whose measured number means nothing to a user (shown without it).
_NO_VALUE = frozenset({"sensors_order"})


#: Checks whose figures mean nothing once the sensors are found swapped (the lengths then
#: come out of the wrong radii, e.g. a negative forearm).
_MOOT_WHEN_SWAPPED = (
    "upper_length_plausible",
    "lower_length_plausible",
    "upper_length_agrees",
    "lower_length_agrees",
)


def shown_checks(report: QualityReport) -> list[QualityCheck]:
    """The checks to list for the user: all, except length checks after a sensor swap."""
    swapped = any(c.name == "sensors_order" and not c.passed for c in report.checks)
    return [c for c in report.checks if not (swapped and c.name in _MOOT_WHEN_SWAPPED)]


def check_line(c: QualityCheck) -> str:
    """One line in plain words: title, what was measured, and for a failure what to do."""
    title = CHECK_TITLES.get(c.name, c.name.replace("_", " ").capitalize())
    value = ""
    if math.isfinite(c.measured) and c.unit and c.name not in _NO_VALUE:
        shown, unit = c.measured, c.unit
        if unit == "m":
            shown, unit = 100.0 * shown, "cm"
        elif unit == "rad/s":
            shown, unit = math.degrees(shown), "°/s"
        elif unit == "deg":
            unit = "°"
        value = f" ({shown:.1f} {unit})".replace(" °)", "°)")
    if c.passed:
        return f"✔ {title}{value}"
    mark = "✘" if c.severity == "error" else "⚠"
    return f"{mark} {title}{value}: {c.message}"


# ----------------------------------------------------------------------------- outcomes


def _aligned_tilt_checks(streams: dict[str, SensorStream]) -> list[QualityCheck]:
    out = []
    for sensor, label in ((UPPER, "upper"), (LOWER, "forearm")):
        acc = streams[sensor].acc
        up = acc.mean(axis=0) / np.linalg.norm(acc.mean(axis=0))
        tilt = float(angle_between_vectors_deg(up, np.array([0.0, 0.0, 1.0])))
        out.append(
            QualityCheck(
                f"{sensor}_sensor_aligned",
                tilt <= MAX_ALIGNED_TILT_DEG,
                tilt,
                MAX_ALIGNED_TILT_DEG,
                "deg",
                f"The {label} sensor is tilted {tilt:.0f}° from the arm's axis: strap it with "
                "its z axis along the arm (as shown in the guide), or choose the mounting "
                "“any orientation” and do the swing.",
            )
        )
    return out


def _still_steady_checks(
    streams: dict[str, SensorStream], t0: float, t1: float, still_s: float
) -> list[QualityCheck]:
    """Duration and steadiness of the still pose [t0, t1] s, with the aligned mode's limits."""
    span = min(
        float(s.t[-1] - s.t[0]) if len(s) > 1 else 0.0 for s in (streams[UPPER], streams[LOWER])
    )
    checks = [
        QualityCheck(
            "still_pose_duration",
            span >= 0.9 * still_s,
            span,
            0.9 * still_s,
            "s",
            f"The still pose was too short ({span:.1f} s): let the arm hang still for "
            f"{still_s:g} s.",
        )
    ]
    g_std = a_std = 0.0
    for s in (streams[UPPER], streams[LOWER]):
        if len(s) < 2:
            continue
        g_std = max(g_std, float(np.sqrt(np.mean(np.sum((s.gyr - s.gyr.mean(0)) ** 2, 1)))))
        a_std = max(a_std, float(np.std(np.linalg.norm(s.acc, axis=1))))
    moved = g_std > STILL_GYRO_STD_RAD_S or a_std > STILL_ACC_STD_M_S2
    checks.append(
        QualityCheck(
            "still_pose_steady",
            not moved,
            math.degrees(g_std),
            math.degrees(STILL_GYRO_STD_RAD_S),
            "°/s",
            f"You moved during the still pose (rotation {math.degrees(g_std):.1f}°/s): let the "
            "arm hang relaxed at your side, palm facing the thigh, and keep still for "
            f"{still_s:g} s.",
        )
    )
    return checks


def aligned_outcome(
    streams: dict[str, SensorStream],
    *,
    upper_length_m: float,
    lower_length_m: float,
    side: str,
    still_s: float,
) -> Outcome:
    """Aligned mounting: the still pose ``streams`` (exactly the still pose) calibrate."""
    report = QualityReport()
    t0 = min(float(streams[UPPER].t[0]), float(streams[LOWER].t[0]))
    for c in _still_steady_checks(streams, t0, t0 + still_s, still_s):
        report.add(c)
    for c in _aligned_tilt_checks(streams):
        report.add(c)
    out = Outcome("aligned", "aligned", report)
    if not report.ok:
        return out
    try:
        out.calibration = align_from_still_pose(
            streams,
            upper_length_m=upper_length_m,
            lower_length_m=lower_length_m,
            side=side,
            still_s=still_s + 1.0,  # the streams hold exactly the still pose
        )
    except StillPoseError as exc:
        report.add(QualityCheck("still_pose_steady", False, math.nan, math.nan, "", str(exc)))
    return out


def swing_outcome(
    streams: dict[str, SensorStream],
    *,
    upper_length_m: float | None,
    lower_length_m: float | None,
    side: str,
) -> Outcome:
    """Any orientation: still pose, swing and rest in ``streams``."""
    from threedarm_gui.core.tracking_setup import lever_arms_again, swing_rerun

    swing = swing_rerun(upper_length_m=upper_length_m, lower_length_m=lower_length_m, side=side)
    res = calibrate_swing(
        streams, upper_length_m=upper_length_m, lower_length_m=lower_length_m, side=side
    )
    return Outcome(
        "swing",
        "any",
        res.report,
        res.calibration if res.ok else None,
        res.estimated_upper_length_m,
        res.estimated_lower_length_m,
        lengths_again=lambda cal, fits: lever_arms_again(
            with_accel_fits(streams, fits), cal, swing
        ),
    )


def refreshed_calibration(
    previous: BodyCalibration, streams: dict[str, SensorStream]
) -> BodyCalibration:
    """``previous`` with the GB heading, gyro biases and field references of today's still
    pose ``streams`` (same subject, same mounting: rotations and lengths are kept)."""
    t0 = min(float(streams[UPPER].t[0]), float(streams[LOWER].t[0]))
    t1 = max(float(streams[UPPER].t[-1]), float(streams[LOWER].t[-1])) + 1.0
    if previous.method == "aligned":
        return align_from_still_pose(
            streams,
            upper_length_m=previous.upper_length_m,
            lower_length_m=previous.lower_length_m,
            side=previous.side,
            still_s=t1 - t0,
        )
    st = {s: still_stats(streams[s], t0, t1, s) for s in (UPPER, LOWER)}
    s2s = {UPPER: previous.upper_sensor_to_segment, LOWER: previous.lower_sensor_to_segment}
    # At the still pose each segment is aligned with GB: q_ENU_GB = q_ENU_sensor ⊗ s2s*.
    # Keep only its heading (GB z is up by definition). Each magnetometer has its own hard
    # iron, so each sees its own north: GB from the upper sensor, and the forearm sensor's
    # difference as its heading offset (as the aligned mode and the swing calibration do).
    head = {
        s: heading_and_tilt(qt.multiply(st[s].q_enu_sensor, qt.conjugate(s2s[s])))[0]
        for s in (UPPER, LOWER)
    }
    changes: dict[str, Any] = {
        "q_enu_gb": qt.from_axis_angle([0.0, 0.0, 1.0], head[UPPER]),
        "lower_heading_offset_rad": math.remainder(head[LOWER] - head[UPPER], 2 * math.pi),
        "gyro_bias_upper_rad_s": st[UPPER].gyro_bias_rad_s,
        "gyro_bias_lower_rad_s": st[LOWER].gyro_bias_rad_s,
        "mag_norm_upper_uT": st[UPPER].mag_norm_uT,
        "mag_norm_lower_uT": st[LOWER].mag_norm_uT,
        "mag_dip_upper_rad": st[UPPER].mag_dip_rad,
        "mag_dip_lower_rad": st[LOWER].mag_dip_rad,
    }
    # Newer calibrations also keep the still pose's mean force and field per sensor.
    names = {f.name for f in dataclasses.fields(previous)}
    for s in (UPPER, LOWER):
        for cal_key, stat_key in (
            (f"still_force_{s}_m_s2", "acc_mean_m_s2"),
            (f"still_field_{s}_uT", "mag_mean_uT"),
        ):
            if cal_key in names and hasattr(st[s], stat_key):
                changes[cal_key] = getattr(st[s], stat_key)
    return dataclasses.replace(previous, **changes)


def previous_outcome(
    previous: BodyCalibration, streams: dict[str, SensorStream], *, mounting: str, still_s: float
) -> Outcome:
    """Reapply ``previous`` after today's still pose ``streams``."""
    report = QualityReport()
    t0 = min(float(streams[UPPER].t[0]), float(streams[LOWER].t[0]))
    for c in _still_steady_checks(streams, t0, t0 + still_s, still_s):
        report.add(c)
    if previous.method == "aligned":
        for c in _aligned_tilt_checks(streams):
            report.add(c)
    out = Outcome("previous", mounting, report)
    out.notes.append(
        "Reusing the saved mounting and lengths: the sensors must sit exactly where they were."
    )
    if report.ok:
        try:
            out.calibration = refreshed_calibration(previous, streams)
        except (StillPoseError, ValueError) as exc:
            report.add(QualityCheck("still_pose_steady", False, math.nan, math.nan, "", str(exc)))
    return out


def kept_moving_outcome(mounting: str, restarts: int, still_s: float) -> Outcome:
    """The still pose never lasted ``still_s``: the countdown restarted ``restarts`` times."""
    report = QualityReport()
    report.add(
        QualityCheck(
            "still_pose_steady",
            False,
            float(restarts),
            0.0,
            "",
            f"You moved during the still pose: the countdown restarted {restarts} times. Let "
            "the arm hang relaxed at your side, palm facing the thigh, stand without swaying "
            f"and keep still for the whole {still_s:g} s.",
        )
    )
    return Outcome("swing" if mounting == "any" else "aligned", mounting, report)


def swing_failed_outcome(message: str) -> Outcome:
    """The swing page gave up (no swing found in time)."""
    report = QualityReport()
    report.add(QualityCheck("phases", False, math.nan, math.nan, "", message))
    return Outcome("swing", "any", report)
