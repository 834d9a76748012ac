"""Aligned mode: the sensors' headings about the long axis found from the elbow's hinge.

A forearm strap turned about the forearm's long axis looks, in the still pose, exactly like
a magnetic (hard-iron) offset between the two sensors; the elbow's hinge tells them apart
once the elbow moves while the upper arm changes direction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.aligned_refinement import (
    aligned_calibration,
    refine_aligned_heading,
    refined_config,
    turn_headings,
)
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.sim import Mounting, MovementSpec, SimConfig, simulate
from threedarm_gui.sim.simulate import SimResult

STRAP_DEG = 10.0


def _session(
    lower_turn_deg: float, kind: str = "free", seed: int = 3
) -> tuple[SimConfig, SimResult]:
    """10 s still pose, then 40 s of ``kind``; the forearm sensor strapped turned by
    ``lower_turn_deg`` about the forearm's long axis (z), the upper one aligned."""
    lower = qt.from_axis_angle([0.0, 0.0, 1.0], math.radians(lower_turn_deg))
    cfg = SimConfig(
        movement=MovementSpec(kind=kind),
        seed=seed,
        duration_s=50.0,
        mounting=Mounting(lower=tuple(float(v) for v in lower)),  # type: ignore[arg-type]
    )
    return cfg, simulate(cfg)


def _lengths(cfg: SimConfig) -> dict[str, float]:
    return {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}


def _wrist_error_cm(cfg: SimConfig, res: SimResult, config: TrackerConfig) -> float:
    out = process_session(res.streams, config)
    assert res.truth is not None
    truth = res.truth.at(out.t)
    sel = out.t >= out.t[0] + cfg.movement.still_s
    return float(np.linalg.norm(out.wrist - truth.wrist, axis=1)[sel].mean() * 100)


def test_a_forearm_strap_turned_10_deg_is_found_and_the_wrist_error_drops() -> None:
    cfg, res = _session(STRAP_DEG)
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    cal, report = aligned_calibration(res.streams, **_lengths(cfg))
    assert report.ok, report.reason
    assert report.relative_heading_deg == pytest.approx(STRAP_DEG, abs=1.0)
    assert abs(report.heading_correction_deg) < 1.0  # the upper sensor is aligned
    assert report.applied == (False, True)
    # The forearm's mounting is now the true one; the still pose had taken the turned
    # strap for part of the forearm sensor's magnetic offset (with its hard iron).
    true_lower = np.asarray(cfg.mounting.lower)
    assert math.degrees(qt.angle_between(cal0.lower_sensor_to_segment, true_lower)) > 9.0
    assert math.degrees(qt.angle_between(cal.lower_sensor_to_segment, true_lower)) < 1.0
    offset_change = math.degrees(cal0.lower_heading_offset_rad - cal.lower_heading_offset_rad)
    assert offset_change == pytest.approx(report.relative_heading_deg, abs=1e-9)
    before = _wrist_error_cm(cfg, res, TrackerConfig(**_lengths(cfg)))
    after = _wrist_error_cm(cfg, res, TrackerConfig(**_lengths(cfg), calibration=cal))
    assert before > 2.0
    assert after < 0.5 * before


def test_without_a_strap_error_little_changes() -> None:
    cfg, res = _session(0.0)
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    cal, report = aligned_calibration(res.streams, **_lengths(cfg))
    assert report.ok, report.reason
    assert abs(report.relative_heading_deg) < 1.0
    assert abs(report.heading_correction_deg) < 1.0
    # Below the hinge model's own bias nothing is turned: the still pose's calibration.
    assert report.applied == (False, False)
    np.testing.assert_array_equal(cal.lower_sensor_to_segment, cal0.lower_sensor_to_segment)
    assert cal.lower_heading_offset_rad == cal0.lower_heading_offset_rad
    before = _wrist_error_cm(cfg, res, TrackerConfig(**_lengths(cfg), calibration=cal0))
    after = _wrist_error_cm(cfg, res, TrackerConfig(**_lengths(cfg), calibration=cal))
    assert after < before + 0.1


def test_the_turned_calibration_keeps_both_segments_at_rest_in_the_still_pose() -> None:
    cfg, res = _session(STRAP_DEG)
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    cal = turn_headings(cal0, math.radians(3.0), math.radians(-7.0))
    z = [0.0, 0.0, 1.0]
    # Each sensor's ENU orientation in the still pose as the still pose saw it (TRIAD).
    q_enu_u = qt.multiply(cal0.q_enu_gb, cal0.upper_sensor_to_segment)
    q_enu_l = qt.multiply(
        qt.from_axis_angle(z, cal0.lower_heading_offset_rad),
        qt.multiply(cal0.q_enu_gb, cal0.lower_sensor_to_segment),
    )
    for c in (cal0, cal):
        seg_u = qt.multiply(qt.multiply(qt.conjugate(c.q_enu_gb), q_enu_u),
                            qt.conjugate(c.upper_sensor_to_segment))  # fmt: skip
        q_gb_l = qt.multiply(qt.from_axis_angle(z, c.lower_heading_offset_rad), c.q_enu_gb)
        seg_l = qt.multiply(qt.multiply(qt.conjugate(q_gb_l), q_enu_l),
                            qt.conjugate(c.lower_sensor_to_segment))  # fmt: skip
        assert math.degrees(qt.angle_between(seg_u, qt.IDENTITY)) < 1e-6
        assert math.degrees(qt.angle_between(seg_l, qt.IDENTITY)) < 1e-6


def test_no_elbow_motion_keeps_the_still_pose_calibration_and_says_why() -> None:
    cfg, res = _session(STRAP_DEG, kind="still")
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    cal, report = refine_aligned_heading(cal0, res.streams, float(res.streams["upper"].t[0]) + 10)
    assert not report.ok
    assert "elbow" in report.reason
    assert cal is cal0


def test_elbow_motion_with_the_upper_arm_hanging_does_not_pin_the_forearm_heading() -> None:
    # Flexion and pronation with the upper arm nearly still: a turn of the forearm about
    # the vertical is then the same as a turned flexion axis, so φ is not observable.
    cfg, res = _session(STRAP_DEG, kind="flexpron")
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    cal, report = aligned_calibration(res.streams, **_lengths(cfg))
    assert not report.ok
    failed = report.checks.first_failure()
    assert failed is not None and failed.name.endswith("precision"), report.reason
    assert cal.lower_sensor_to_segment.tolist() == cal0.lower_sensor_to_segment.tolist()


def test_refined_config_leaves_given_calibrations_and_per_sensor_filters_alone() -> None:
    cfg, res = _session(STRAP_DEG)
    cal0 = align_from_still_pose(res.streams, **_lengths(cfg))
    given = TrackerConfig(**_lengths(cfg), calibration=cal0)
    assert refined_config(res.streams, given) == (given, None)
    vqf = TrackerConfig(**_lengths(cfg), filter="vqf")
    assert refined_config(res.streams, vqf) == (vqf, None)
    new, report = refined_config(res.streams, TrackerConfig(**_lengths(cfg)))
    assert report is not None and report.ok
    assert new.calibration is not None and new.calibration.method == "aligned"


def test_a_long_session_is_refined_from_its_start_as_from_the_whole(monkeypatch) -> None:
    # A shift-long session is not resampled whole: the rest and the fit window are found
    # in its first minutes (HEAD_S, shortened here to keep the test small).
    import threedarm_gui.core.aligned_refinement as ar

    lower = qt.from_axis_angle([0.0, 0.0, 1.0], math.radians(STRAP_DEG))
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), seed=4, duration_s=220.0,
        mounting=Mounting(lower=tuple(float(v) for v in lower)),  # type: ignore[arg-type]
    )  # fmt: skip
    streams = simulate(cfg).streams
    calls: list[float] = []
    real = ar.resample_streams
    monkeypatch.setattr(ar, "resample_streams", lambda s, **kw: calls.append(
        float(s["upper"].t[-1])) or real(s, **kw))  # fmt: skip
    monkeypatch.setattr(ar, "HEAD_S", 150.0)
    cal, report = aligned_calibration(streams, **_lengths(cfg))
    assert calls and max(calls) < 161.0  # only the head (still pose + 150 s) was resampled
    monkeypatch.setattr(ar, "HEAD_S", 1e9)
    cal_all, report_all = aligned_calibration(streams, **_lengths(cfg))
    assert max(calls) > 210.0  # this time the whole session
    assert report.ok and report_all.ok and report.applied == report_all.applied == (False, True)
    assert report.t_anchor == report_all.t_anchor
    assert report.relative_heading_deg == pytest.approx(report_all.relative_heading_deg, abs=0.05)
    for a, b in [
        (cal.lower_sensor_to_segment, cal_all.lower_sensor_to_segment),
        (cal.upper_sensor_to_segment, cal_all.upper_sensor_to_segment),
    ]:
        assert math.degrees(qt.angle_between(a, b)) < 0.05


def test_an_upper_heading_not_pinned_down_keeps_the_forearms_turn_and_clock() -> None:
    # Every realistic effect but the outages: the elbow motion leaves the upper heading δ
    # ±2.6° (over the 1° limit), while the forearm's clock offset is pinned to a few ms.
    # Before, the failed δ check threw away τ too (up to 2.7° RMS of pronation on such files);
    # φ stays out with δ (its standard error is optimistic while the elbow axis is loose).
    from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
    from threedarm_gui.core.tracking_setup import tracking_setup
    from threedarm_gui.sim import EFFECTS, Realism, SensorModel
    from threedarm_gui.sim.simulate import ArmSimulator

    effects = tuple(e for e in EFFECTS if e != "outages")
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=70.0, seed=305, sensors=SensorModel(),
        realism=Realism(effects),
    )  # fmt: skip
    streams, _ = accel_corrected_streams(simulate(cfg).streams, set())
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    report = setup.heading
    assert report is not None and not report.checks.ok
    failed = [c.name for c in report.checks.checks if not c.passed and c.severity == "error"]
    assert failed == ["elbow_axis_precision"]
    assert report.applied == (False, False)  # neither δ nor φ is used
    clocks = ArmSimulator(cfg).clocks
    t = np.array([40.0])
    truth = float(clocks["lower"](t)[0] - clocks["upper"](t)[0])
    tau = setup.config.calibration.lower_time_offset_s
    assert report.lag_applied and abs(tau - truth) < 0.005, (tau, truth)
