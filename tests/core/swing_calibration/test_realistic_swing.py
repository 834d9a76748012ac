"""Swing calibration on realistic executions (``sim.realistic``: sensors on the skin, straps,
soft tissue, datasheet sensor errors, outages, clock offsets, a dipole field, patient swings):
good executions pass with joint-to-joint lengths, and each check refuses a realistic
execution that violates it."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.swing_calibration import SENSOR_TO_JOINT_M
from threedarm_gui.core.swing_calibration import calibrate_swing as _calibrate_swing
from threedarm_gui.core.swing_calibration.phases import detect_phases
from threedarm_gui.core.swing_calibration.signals import resample_streams
from threedarm_gui.sim import EFFECTS, MovementSpec, Realism, SimConfig, SwingParams, simulate

#: Sensors strapped as instructed: the lower one a few cm above the wrist.
calibrate_swing = functools.partial(_calibrate_swing, sensor_to_joint_m=SENSOR_TO_JOINT_M)
#: Seeds of the pass-rate test (not those of the benchmarks, which use 1…N).
GOOD_SEEDS = range(3000, 3020)
NOT_PATIENT = Realism(tuple(e for e in EFFECTS if e != "patient"))
ALL = Realism.all()


def realistic(
    seed: int,
    realism: Realism = ALL,
    swing: SwingParams | None = None,
    free_s: float = 20.0,
    **kw: object,
) -> tuple[SimConfig, dict[str, SensorStream]]:
    """Still pose, swing, rest, then ``free_s`` of free movement (elbow and shoulder)."""
    sw = swing or SwingParams()
    cfg = SimConfig(
        movement=MovementSpec(kind="swing", free_after=free_s > 0, swing=sw),
        seed=seed,
        duration_s=10.0 + max(sw.duration_s, 7.0) + 5.0 + free_s,
        realism=realism,
        **kw,  # type: ignore[arg-type]
    )
    return cfg, simulate(cfg, with_truth=False).streams


@pytest.mark.slow
def test_good_patient_executions_pass_with_joint_to_joint_lengths() -> None:
    passed, errs = 0, []
    for seed in GOOD_SEEDS:
        cfg, streams = realistic(seed, free_s=40.0)
        r = calibrate_swing(streams)
        if r.ok and r.calibration is not None:
            passed += 1
            errs.append(
                (
                    abs(r.calibration.upper_length_m - cfg.upper_length_m),
                    abs(r.calibration.lower_length_m - cfg.lower_length_m),
                )
            )
    assert passed >= 0.95 * len(GOOD_SEEDS), passed
    e = np.array(errs)
    # Upper arm: shoulder and elbow centres measured; forearm: the wrist sensor's unseen
    # 2–5 cm distance from the wrist is taken as 3.5 cm.
    assert np.mean(e[:, 0]) < 0.02 and np.max(e[:, 0]) < 0.06, e[:, 0]
    assert np.mean(e[:, 1]) < 0.015 and np.max(e[:, 1]) < 0.035, e[:, 1]


def test_sensor_positions_and_clock_offset_are_reported() -> None:
    cfg, streams = realistic(3001, Realism(("skin", "clock")), free_s=30.0)
    r = calibrate_swing(streams)
    assert r.ok and r.joint_centre is not None
    from threedarm_gui.sim import ArmSimulator

    sim = ArmSimulator(cfg)
    # Upper sensor relative to the shoulder and lower sensor relative to the elbow, in the
    # segments' axes (aligned mounting: the sensor frames are the segment frames).
    np.testing.assert_allclose(r.upper_sensor_position_m, sim.placements["upper"].r_m, atol=0.01)
    np.testing.assert_allclose(r.lower_sensor_position_m, sim.placements["lower"].r_m, atol=0.01)
    true_lag = sim.clocks["lower"].offset_s - sim.clocks["upper"].offset_s
    assert abs(r.lower_time_offset_s - true_lag) < 0.005
    # Precise enough to be removed: the calibration keeps it for the tracker.
    assert r.report.by_name("clock_offset").passed
    assert r.calibration.lower_time_offset_s == r.lower_time_offset_s


def test_an_imprecise_clock_offset_is_not_kept() -> None:
    from threedarm_gui.core.swing_calibration.calibrate import _clock_check
    from threedarm_gui.core.swing_calibration.joint_centre import ClockOffset

    assert _clock_check(ClockOffset(0.03, 0.002, 0.999, True)).passed
    assert not _clock_check(ClockOffset(0.03, 0.02, 0.999, True)).passed  # ±20 ms
    assert not _clock_check(ClockOffset(0.15, 0.002, 0.999, False)).passed  # at the search edge
    check = _clock_check(ClockOffset(0.0, float("nan"), float("nan"), False))  # no swing
    assert not check.passed and check.severity == "warning"


def test_a_large_gyro_bias_still_finds_the_still_pose() -> None:
    _, streams = realistic(3002, Realism(("skin",)), free_s=0.0)
    bias = np.radians([7.0, -5.0, 4.0])  # 9.9 °/s in all: beyond the motion thresholds
    biased = {k: dataclasses.replace(s, gyr=s.gyr + bias) for k, s in streams.items()}
    ph = detect_phases(resample_streams(biased))
    assert 9.0 < ph.still_duration_s < 10.5
    plain, r = calibrate_swing(streams), calibrate_swing(biased)
    assert r.ok, str(r.report)
    assert r.calibration is not None and plain.calibration is not None
    found = r.calibration.gyro_bias_upper_rad_s - plain.calibration.gyro_bias_upper_rad_s
    np.testing.assert_allclose(found, bias, atol=np.radians(0.05))


def test_a_slow_low_swing_is_accepted() -> None:
    # 50° in 7 s, the slowest and lowest patient swing, then some elbow motion.
    slow = SwingParams(amplitude_deg=50.0, duration_s=7.0)
    _, streams = realistic(3003, NOT_PATIENT, slow, free_s=15.0)
    r = calibrate_swing(streams)
    assert r.ok, str(r.report)


def test_too_slow_to_detect_says_so() -> None:
    slow = SwingParams(amplitude_deg=40.0, duration_s=12.0)
    _, streams = realistic(3004, NOT_PATIENT, slow, free_s=0.0)
    r = calibrate_swing(streams)
    first = r.report.first_failure()
    assert first is not None and first.name == "phases"
    assert "too slow" in first.message


VIOLATIONS = {
    "moved during the still pose": (
        {"swing": SwingParams(still_sway_deg=2.0)},
        ("still_pose_duration", "still_pose_steady"),
    ),
    "swing too small": ({"swing": SwingParams(amplitude_deg=20.0)}, ("swing_amplitude",)),
    "swing too fast": ({"swing": SwingParams(duration_s=0.8)}, ("swing_speed", "swing_duration")),
    # A bent elbow also takes the forearm out of the swing plane.
    "elbow bent": (
        {"swing": SwingParams(elbow_bent_deg=30.0)},
        ("elbow_straight", "elbow_steady", "swing_plane"),
    ),
}


@pytest.mark.parametrize("case", list(VIOLATIONS))
def test_realistic_violation_is_refused_by_its_check(case: str) -> None:
    kw, expected = VIOLATIONS[case]
    hits = 0
    seeds = range(3100, 3103)
    for seed in seeds:
        _, streams = realistic(seed, NOT_PATIENT, free_s=0.0, **kw)  # type: ignore[arg-type]
        r = calibrate_swing(streams)
        first = r.report.first_failure()
        hits += first is not None and first.name in expected
    assert hits >= len(seeds) - 1, hits


def test_a_moving_shoulder_fails_the_fit() -> None:
    # Patient swings (slow: the residual is judged against a floor, not the small signal).
    fails = 0
    for seed in range(3200, 3203):
        _, streams = realistic(seed, free_s=0.0, shoulder_rms_m=0.05)
        r = calibrate_swing(streams)
        fails += not r.report.by_name("fit_residual").passed
    assert fails >= 2, fails


def test_swapped_realistic_sensors_are_refused() -> None:
    _, s = realistic(3005, NOT_PATIENT, free_s=0.0)
    r = calibrate_swing({"upper": s["lower"], "lower": s["upper"]})
    first = r.report.first_failure()
    assert first is not None and first.name == "sensors_order"


def test_the_live_tracker_learns_a_large_gyro_bias_at_rest() -> None:
    from threedarm_gui.core.swing_calibration import SwingPhaseTracker
    from threedarm_gui.sim import merge_samples

    _, streams = realistic(3002, Realism(("skin",)), free_s=0.0)
    bias = np.radians([7.0, -5.0, 4.0])  # 9.9 °/s: the raw |ω| never falls below "quiet"
    biased = {k: dataclasses.replace(s, gyr=s.gyr + bias) for k, s in streams.items()}
    rate_hz = 1.0 / float(np.median(np.diff(streams["upper"].t)))
    tracker = SwingPhaseTracker(rate_hz=rate_hz)
    phases: list[str] = []
    for sample in merge_samples(biased):
        phase = tracker.push(sample).phase
        if not phases or phases[-1] != phase:
            phases.append(phase)
    assert phases == ["waiting_still", "still", "swinging", "done"], phases
    assert tracker.phases_times["t_still_end"] - tracker.phases_times["t_still_start"] > 8.0
    assert tracker.status.peak_angle_deg > 0.8 * SwingParams().amplitude_deg


def _long_axis_error_deg(q_sensor_to_segment: np.ndarray, cfg: SimConfig) -> float:
    """|error| (deg) about the upper arm's long axis of a sensor-to-segment rotation,
    against the mean true mounting over the free movement."""
    from scipy.spatial.transform import Rotation

    def rot(q: np.ndarray) -> Rotation:
        return Rotation.from_quat(np.asarray(q, dtype=float)[..., [1, 2, 3, 0]])

    truth = simulate(cfg).truth
    assert truth is not None
    moving = truth.phase == "moving"
    mount = (rot(truth.q_upper_gb).inv() * rot(truth.sensor_gb("upper")))[moving].mean()
    return abs(float((rot(q_sensor_to_segment) * mount.inv()).as_rotvec(degrees=True)[2]))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3102, 3103, 3104, 3105])
def test_the_elbow_refinement_does_not_turn_a_good_swing_heading(seed: int) -> None:
    """Realistic mode with every effect off: the swing's own heading is a few tenths of a
    degree off, and the refinement from the elbow must not make it worse. Before it fitted
    the gyro biases the rest left, the drift of the integrated relative orientation turned
    these four by 0.8-2.0 deg; now they are within 0.1 deg."""
    cfg, streams = realistic(seed, Realism(()), free_s=40.0)
    r = _calibrate_swing(streams, sensor_to_joint_m=0.0)  # sensors on the joints
    assert r.ok and r.calibration is not None and r.swing_calibration is not None
    assert r.elbow_axis is not None and r.elbow_axis.ok, str(r.report)
    own = _long_axis_error_deg(r.swing_calibration.upper_sensor_to_segment, cfg)
    used = _long_axis_error_deg(r.calibration.upper_sensor_to_segment, cfg)
    assert used < 0.3, (own, used)
