"""Heading of the swing calibration refined from the elbow's flexion axis.

A swing plane turned about the vertical by β looks exactly like a correct swing, so the swing
alone leaves GB and both sensor-to-segment rotations turned by β about the vertical (the
long axis of both segments at the calibration pose). Elbow flexion reveals the upper arm's
flexion axis y_U in the upper sensor's frame (:mod:`joint_axis`): in the segment frame the
swing found, that axis should be y. The angle δ that turns it onto y about the vertical is
the missing heading; both sensor-to-segment rotations and GB turn by it together (the swing
already got the two sensors' relative heading right):

    s2s ← Rz(δ) ⊗ s2s   (both sensors),      q_ENU_GB ← q_ENU_GB ⊗ Rz(δ)*.

The relative orientation of the two sensors is integrated from a rest in the calibration
pose (arm hanging, elbow straight, palm at the thigh), where it is known from the
calibration. Batch: :func:`refine_with_elbow_axis`; live: :class:`ElbowAxisRefiner`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample, SensorStream
from threedarm_gui.core.sensor_clock import stream_on_upper_clock
from threedarm_gui.core.swing_calibration.joint_axis import (
    JointAxisFit,
    fit_elbow_axes_and_biases,
)
from threedarm_gui.core.swing_calibration.phases import PhaseParams, motion_signals
from threedarm_gui.core.swing_calibration.quality import (
    QualityCheck,
    QualityReport,
    at_least,
    at_most,
)
from threedarm_gui.core.swing_calibration.signals import (
    SENSORS,
    CalibrationError,
    CommonGrid,
    angle_between_vectors_deg,
    resample_streams,
)

Array = NDArray[np.float64]
_Z = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])

#: The fit uses at most this much tracking after the rest (s): the biases it fits are taken
#: as constant, and on a whole session (``threedarm process`` calibrates on the recording)
#: a fit over hours would cost seconds and see the gyros' biases wander.
MAX_FIT_S = 60.0

MOVE_ELBOW = "bend and straighten the elbow fully a few times (turning the forearm is fine)"


@dataclass(frozen=True)
class ElbowAxisLimits:
    """Limits of the refinement's checks (units in the names)."""

    min_anchor_s: float = 0.5  # rest in the calibration pose to start the integration from
    anchor_pose_deg: float = 8.0  # its gravity direction this close to the calibration's
    min_flexion_range_deg: float = 40.0
    max_heading_std_deg: float = 0.5
    max_relative_residual: float = 0.25
    max_axis_tilt_deg: float = 20.0  # flexion axis off the horizontal at the pose
    max_heading_correction_deg: float = 45.0


@dataclass(frozen=True)
class ElbowCheckAdvice:
    """What to tell the user when a check of the elbow-axis fit fails, as ``str.format``
    templates with ``{range_deg}`` the flexion range, ``{std_deg}`` the heading's standard
    error, ``{residual_pct}`` the fit's residual (% of the signal), ``{tilt_deg}`` the
    axis's tilt, ``{correction_deg}`` the heading correction's size and ``{move}``
    :data:`MOVE_ELBOW`. A refinement has its own where the cause differs (a swing out of
    the side plane, a sensor strapped turned on the arm)."""

    flexion_range: str
    axis_precision: str
    axis_tilt: str
    heading_correction: str
    axis_residual: str = (
        "The movement does not fit an elbow (residual {residual_pct:.0f}% of the signal): "
        "strap the sensors firmly and move the elbow again."
    )


#: The swing calibration's advice: its heading comes from the swing plane.
SWING_ADVICE = ElbowCheckAdvice(
    flexion_range="Not enough elbow motion to refine the heading (the elbow moved over "
    "{range_deg:.0f}°): {move}.",
    axis_precision="The elbow motion does not pin the elbow axis down well enough "
    "(±{std_deg:.1f}°): {move}, keeping the shoulder still.",
    axis_tilt="The elbow axis found is tilted {tilt_deg:.0f}° from across the upper arm: check "
    "that the upper sensor has not slipped, then calibrate again.",
    heading_correction="The elbow says the swing was {correction_deg:.0f}° away from the side "
    "plane: swing straight out to the side, in line with your shoulders, and calibrate again.",
)


def elbow_axis_checks(
    lim: ElbowAxisLimits,
    advice: ElbowCheckAdvice,
    *,
    flexion_range_deg: float,
    heading_std_deg: float,
    relative_residual: float,
    axis_tilt_deg: float,
    heading_correction_deg: float,
    more_precision: Sequence[QualityCheck] = (),
) -> list[QualityCheck]:
    """The checks of an elbow-axis fit that both refinements make, in order: the flexion
    range (deg), the heading's standard error (deg), then ``more_precision`` (checks of
    other fitted quantities' precision), the fit's relative residual, the axis's tilt from
    the horizontal (deg) and the size of the heading correction (deg)."""
    corr = abs(heading_correction_deg)
    values = {
        "range_deg": flexion_range_deg,
        "std_deg": heading_std_deg,
        "residual_pct": 100 * relative_residual,
        "tilt_deg": axis_tilt_deg,
        "correction_deg": corr,
        "move": MOVE_ELBOW,
    }
    return [
        at_least(
            "elbow_flexion_range", flexion_range_deg, lim.min_flexion_range_deg, "deg",
            advice.flexion_range.format(**values),
        ),
        at_most(
            "elbow_axis_precision", heading_std_deg, lim.max_heading_std_deg, "deg",
            advice.axis_precision.format(**values),
        ),
        *more_precision,
        at_most(
            "elbow_axis_residual", relative_residual, lim.max_relative_residual, "",
            advice.axis_residual.format(**values),
        ),
        at_most(
            "elbow_axis_tilt", axis_tilt_deg, lim.max_axis_tilt_deg, "deg",
            advice.axis_tilt.format(**values),
        ),
        at_most(
            "heading_correction", corr, lim.max_heading_correction_deg, "deg",
            advice.heading_correction.format(**values),
        ),
    ]  # fmt: skip


@dataclass
class ElbowAxisReport:
    """What the refinement found; ``ok`` False means the calibration was left unchanged.

    ``heading_correction_deg`` δ (about GB z, positive counter-clockwise seen from above);
    ``heading_std_deg`` its standard error; ``axis_tilt_deg`` the flexion axis's angle from
    the horizontal at the pose; ``t_anchor`` (s) the rest the integration started from;
    ``fit`` the joint-axis fit (None when it could not run); ``checks`` every check.
    """

    checks: QualityReport = field(default_factory=QualityReport)
    heading_correction_deg: float = float("nan")
    heading_std_deg: float = float("nan")
    axis_tilt_deg: float = float("nan")
    t_anchor: float = float("nan")
    fit: JointAxisFit | None = None

    @property
    def ok(self) -> bool:
        return bool(self.checks.checks) and self.checks.ok

    @property
    def reason(self) -> str:
        """The first failure's advice, or an empty string."""
        first = self.checks.first_failure()
        return first.message if first is not None else ""


def _pose_up(calibration: BodyCalibration) -> dict[str, Array]:
    """Up direction in each sensor's axes at the calibration pose (GB z seen by it)."""
    return {
        UPPER: qt.rotate(qt.conjugate(calibration.upper_sensor_to_segment), _Z),
        LOWER: qt.rotate(qt.conjugate(calibration.lower_sensor_to_segment), _Z),
    }


def pose_rests(
    grid: CommonGrid, calibration: BodyCalibration, lim: ElbowAxisLimits, pp: PhaseParams
) -> list[tuple[int, int]]:
    """[start, stop) index runs where both sensors are quiet in the calibration pose."""
    quiet = ~motion_signals(grid, pp).moving
    up = _pose_up(calibration)
    padded = np.concatenate([[False], quiet, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    runs = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if (b - a) * grid.dt < lim.min_anchor_s:
            continue
        in_pose = all(
            float(angle_between_vectors_deg(grid.acc[s][a:b].mean(axis=0), up[s]))
            < lim.anchor_pose_deg
            for s in SENSORS
        )
        if in_pose:
            runs.append((int(a), int(b)))
    return runs


def _heading(calibration: BodyCalibration, fit: JointAxisFit) -> tuple[float, float, float]:
    """δ (rad) turning the flexion axis onto y about z, its standard error, the axis tilt."""
    r = qt.to_matrix(calibration.upper_sensor_to_segment)
    v = r @ fit.j1_upper  # flexion axis in the swing's segment frame
    if v[1] < 0.0:
        v = -v
    h2 = float(v[0] ** 2 + v[1] ** 2)
    delta = math.atan2(float(v[0]), float(v[1]))
    grad = r.T @ (np.array([v[1], -v[0], 0.0]) / max(h2, 1e-12))
    std = math.sqrt(max(float(grad @ fit.j1_cov @ grad), 0.0))
    tilt = math.degrees(math.asin(min(1.0, abs(float(v[2])) / math.sqrt(float(v @ v)))))
    return delta, std, tilt


def turn_heading(calibration: BodyCalibration, delta_rad: float) -> BodyCalibration:
    """The calibration with GB and both sensor-to-segment rotations turned by ``delta_rad``
    about the vertical (GB z): s2s ← Rz(δ) ⊗ s2s, q_ENU_GB ← q_ENU_GB ⊗ Rz(δ)*."""
    q_c = qt.from_axis_angle(_Z, delta_rad)
    return dataclasses.replace(
        calibration,
        upper_sensor_to_segment=qt.normalize(qt.multiply(q_c, calibration.upper_sensor_to_segment)),
        lower_sensor_to_segment=qt.normalize(qt.multiply(q_c, calibration.lower_sensor_to_segment)),
        q_enu_gb=qt.normalize(qt.multiply(calibration.q_enu_gb, qt.conjugate(q_c))),
    )


def nearest_pose_rest(
    grid: CommonGrid,
    calibration: BodyCalibration,
    lim: ElbowAxisLimits,
    pp: PhaseParams,
    k_from: int,
    report: ElbowAxisReport,
    pose_name: str,
) -> tuple[int, int] | None:
    """The [start, stop) indices of the rest in the calibration pose nearest to sample
    ``k_from`` (containing it, else the closest; earlier wins a tie), recorded in ``report``
    (``t_anchor`` and the ``elbow_anchor`` check); None, with the failed check, if there is
    none. ``pose_name`` names the pose in the advice."""
    rests = pose_rests(grid, calibration, lim, pp)
    if not rests:
        report.checks.add(
            QualityCheck(
                "elbow_anchor", False, 0.0, lim.min_anchor_s, "s",
                f"No moment with the arm hanging still in the {pose_name} to start from: let "
                f"the arm hang still at your side for a second, then {MOVE_ELBOW}.",
            )
        )  # fmt: skip
        return None
    a, b = min(rests, key=lambda r: (max(r[0] - k_from, k_from - r[1] + 1, 0), r[0]))
    report.t_anchor = float(grid.t[a])
    report.checks.add(
        QualityCheck("elbow_anchor", True, (b - a) * grid.dt, lim.min_anchor_s, "s", "")
    )
    return a, b


def refine_on_grid(
    calibration: BodyCalibration,
    grid: CommonGrid,
    t_from: float,
    limits: ElbowAxisLimits | None = None,
    phase_params: PhaseParams | None = None,
) -> tuple[BodyCalibration, ElbowAxisReport]:
    """:func:`refine_with_elbow_axis` on streams already on a :class:`CommonGrid`."""
    lim = limits or ElbowAxisLimits()
    pp = phase_params or PhaseParams()
    report = ElbowAxisReport()
    add = report.checks.add
    k_from = grid.index(t_from)
    anchor = nearest_pose_rest(grid, calibration, lim, pp, k_from, report, "calibration pose")
    if anchor is None:
        return calibration, report
    a, b = anchor
    bias = {s: grid.gyr[s][a:b].mean(axis=0) for s in SENSORS}
    q_ul0 = qt.multiply(
        qt.conjugate(calibration.upper_sensor_to_segment), calibration.lower_sensor_to_segment
    )
    k0 = (a + b) // 2
    stop = max(k_from, b) + round(MAX_FIT_S / grid.dt)
    w_u = grid.gyr[UPPER][k0:stop] - bias[UPPER]
    w_l = grid.gyr[LOWER][k0:stop] - bias[LOWER]
    # The relative orientation is integrated across radio gaps on the grid's interpolated
    # values. Ending the fit at the first gap it could not bridge (gap_bridge, as the
    # aligned refinement does) was tried: on sessions with outages alone the swing wrist got
    # worse (diagnostic seeds 201-210: 0.81 -> 0.89 cm), the short gaps' interpolation
    # costing less than the data left out.
    j1_init = qt.rotate(qt.conjugate(calibration.upper_sensor_to_segment), _Y)
    j2_init = qt.rotate(qt.conjugate(calibration.lower_sensor_to_segment), _Z)
    try:
        fit = fit_elbow_axes_and_biases(
            w_u, w_l, grid.dt, q_ul0, max(k_from, b) - k0, j1_init, j2_init
        ).fit
    except (CalibrationError, np.linalg.LinAlgError, ValueError) as exc:
        add(
            QualityCheck(
                "elbow_flexion_range",
                False,
                0.0,
                lim.min_flexion_range_deg,
                "deg",
                f"Not enough elbow motion to refine the heading ({exc}): {MOVE_ELBOW}.",
            )
        )
        return calibration, report
    report.fit = fit
    delta, std, tilt = _heading(calibration, fit)
    report.heading_correction_deg = math.degrees(delta)
    report.heading_std_deg = math.degrees(std)
    report.axis_tilt_deg = tilt
    for check in elbow_axis_checks(
        lim,
        SWING_ADVICE,
        flexion_range_deg=fit.flexion_range_deg,
        heading_std_deg=report.heading_std_deg,
        relative_residual=fit.relative_residual,
        axis_tilt_deg=tilt,
        heading_correction_deg=report.heading_correction_deg,
    ):
        add(check)
    if not report.checks.ok:
        return calibration, report
    return turn_heading(calibration, delta), report


def refine_with_elbow_axis(
    calibration: BodyCalibration,
    streams: dict[str, SensorStream],
    t_from: float,
    *,
    limits: ElbowAxisLimits | None = None,
    phase_params: PhaseParams | None = None,
) -> tuple[BodyCalibration, ElbowAxisReport]:
    """Correct the heading of a swing calibration from elbow motion after ``t_from`` (s).

    ``streams``: ``upper`` and ``lower`` :class:`SensorStream` containing, at or near
    ``t_from``, a rest of at least ``limits.min_anchor_s`` with the arm in the calibration
    pose (the rest after the swing), followed by tracking with elbow flexion (pronation may
    go along). Returns the refined calibration and the report; when a check fails (not
    enough elbow motion, no rest in the pose, a fit that does not explain the data) the
    calibration is returned unchanged and ``report.reason`` says what to do. The forearm's
    time stamps are first put on the upper sensor's clock with the calibration's offset.
    """
    if LOWER in streams:
        lower = stream_on_upper_clock(streams[LOWER], calibration.lower_time_offset_s)
        streams = {**streams, LOWER: lower}
    grid = resample_streams(streams)
    return refine_on_grid(calibration, grid, t_from, limits, phase_params)


@dataclass(frozen=True)
class RefinerStatus:
    """Live refinement progress: ``state`` one of ``collecting``, ``refined``, ``gave_up``;
    ``elapsed_s`` of tracking buffered; ``message`` for the user."""

    state: str
    elapsed_s: float
    message: str


class ElbowAxisRefiner:
    """Live heading refinement for the tracker / wizard: feed the samples that follow the
    calibration (starting with the arm still in the pose), read :attr:`calibration`.

    Every ``retry_every_s`` after ``min_tracking_s`` of buffered tracking it runs
    :func:`refine_with_elbow_axis` on the buffer; the first accepted result is kept
    (``state`` ``refined``). After ``max_tracking_s`` without success it gives up and keeps
    the swing calibration (``state`` ``gave_up``, :attr:`report` says why).
    """

    #: What is kept when the refinement gives up (for the user's message).
    kept = "swing calibration"

    def __init__(
        self,
        calibration: BodyCalibration,
        *,
        min_tracking_s: float = 10.0,
        retry_every_s: float = 5.0,
        max_tracking_s: float = 120.0,
        limits: ElbowAxisLimits | None = None,
    ) -> None:
        self.swing_calibration = calibration
        self.min_tracking_s = min_tracking_s
        self.retry_every_s = retry_every_s
        self.max_tracking_s = max_tracking_s
        self.limits = limits
        self._buf: dict[str, list[ImuSample]] = {s: [] for s in SENSORS}
        self._t0: float | None = None
        self._t_last_try: float | None = None
        self._state = "collecting"
        self.refined: BodyCalibration | None = None
        self.report: ElbowAxisReport | None = None

    @property
    def calibration(self) -> BodyCalibration:
        """The refined calibration once accepted, else the swing calibration."""
        return self.refined if self.refined is not None else self.swing_calibration

    @property
    def status(self) -> RefinerStatus:
        elapsed = 0.0
        if self._t0 is not None and self._buf[UPPER]:
            elapsed = self._buf[UPPER][-1].t - self._t0
        if self._state == "refined" and self.report is not None:
            msg = (
                f"Heading refined from the elbow axis by {self.report.heading_correction_deg:+.1f}°"
                f" (±{self.report.heading_std_deg:.1f}°)."
            )
        elif self._state == "gave_up":
            msg = "Heading not refined: " + (self.report.reason if self.report else "no data")
        else:
            msg = f"Move normally and {MOVE_ELBOW} to refine the heading."
        return RefinerStatus(self._state, elapsed, msg)

    def push_many(self, samples: list[ImuSample]) -> RefinerStatus:
        for s in samples:
            self.push(s)
        return self.status

    def push(self, sample: ImuSample) -> None:
        """Buffer one sample; may run a refinement attempt (up to about 0.2 s) on an upper
        sample."""
        if self._state != "collecting" or sample.sensor not in self._buf:
            return
        self._buf[sample.sensor].append(sample)
        if sample.sensor != UPPER:
            return
        if self._t0 is None:
            self._t0 = sample.t
        elapsed = sample.t - self._t0
        due = self._t_last_try is None or sample.t - self._t_last_try >= self.retry_every_s
        if elapsed >= self.min_tracking_s and due and len(self._buf[LOWER]) >= 10:
            self._t_last_try = sample.t
            self._attempt()
            if self._state == "collecting" and elapsed >= self.max_tracking_s:
                self._state = "gave_up"

    def _refine(
        self, calibration: BodyCalibration, streams: dict[str, SensorStream], t_from: float
    ) -> tuple[BodyCalibration, ElbowAxisReport]:
        """One attempt on the buffer (a subclass refines another calibration)."""
        return refine_with_elbow_axis(calibration, streams, t_from, limits=self.limits)

    def _streams(self, buf: dict[str, list[ImuSample]]) -> dict[str, SensorStream]:
        """The buffered samples as streams (a subclass may correct them)."""
        return {s: SensorStream.from_samples(buf[s]) for s in SENSORS}

    def _attempt(self) -> None:
        streams = self._streams(self._buf)
        assert self._t0 is not None
        try:
            cal, rep = self._refine(self.swing_calibration, streams, self._t0)
        except CalibrationError:
            return
        self.report = rep
        if rep.ok:
            self.refined = cal
            self._state = "refined"
            self._refined_on(self._buf)
            self._buf = {s: [] for s in SENSORS}

    def _refined_on(self, buf: dict[str, list[ImuSample]]) -> None:
        """The samples of the accepted attempt (a subclass may keep them)."""
