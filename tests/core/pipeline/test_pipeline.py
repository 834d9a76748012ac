"""The tracking pipeline end to end on simulated sessions: accuracy, live == batch, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from threedarm_gui.core.pipeline import ArmTracker, TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.still_pose import StillPoseError
from threedarm_gui.sim import MovementSpec, SensorModel, SimConfig, merge_samples, simulate


@pytest.fixture(scope="module")
def protocol():
    return simulate(SimConfig(movement=MovementSpec(kind="test1"), seed=4))


def errors_cm(res, out) -> tuple[float, float]:
    truth = res.truth.at(out.t)
    sel = out.t >= out.t[0] + 10.0
    e = np.linalg.norm(out.elbow - truth.elbow, axis=1)[sel].mean() * 100
    w = np.linalg.norm(out.wrist - truth.wrist, axis=1)[sel].mean() * 100
    return float(e), float(w)


def test_tracks_abduction_within_a_centimetre(protocol) -> None:
    out = process_session(protocol.streams, TrackerConfig())
    e, w = errors_cm(protocol, out)
    assert e < 0.5 and w < 1.5, (e, w)
    assert np.all(np.isfinite(out.elbow)) and np.all(np.isfinite(out.wrist))
    # The arm really went up: the elbow reached shoulder height.
    assert out.elbow[:, 2].max() > -0.05


def test_live_and_batch_agree_sample_for_sample(protocol) -> None:
    cfg = TrackerConfig()
    batch = process_session(protocol.streams, cfg)
    tracker = ArmTracker(cfg)
    poses = []
    for s in merge_samples(protocol.streams):
        poses += tracker.push(s)
    poses += tracker.flush()
    assert tracker.phase == "tracking"
    assert len(poses) == len(batch)
    np.testing.assert_allclose([p.t for p in poses], batch.t)
    np.testing.assert_allclose(np.array([p.elbow for p in poses]), batch.elbow, atol=1e-9)
    np.testing.assert_allclose(np.array([p.wrist for p in poses]), batch.wrist, atol=1e-9)


def test_constraint_helps_under_magnetic_disturbance_in_a_long_session() -> None:
    from threedarm_gui.sim import MagneticDisturbance

    sensors = SensorModel(
        disturbances=(MagneticDisturbance("lower", 40.0, 70.0, (-20.0, 10.0, 10.0)),)
    )
    res = simulate(
        SimConfig(movement=MovementSpec(kind="free"), duration_s=180.0, seed=2, sensors=sensors)
    )
    with_c = errors_cm(res, process_session(res.streams, TrackerConfig(filter="ekf")))
    without = errors_cm(
        res, process_session(res.streams, TrackerConfig(filter="ekf-unconstrained"))
    )
    assert with_c[0] + with_c[1] < without[0] + without[1], (with_c, without)


def test_session_that_does_not_start_still_is_refused() -> None:
    res = simulate(
        SimConfig(movement=MovementSpec(kind="free", still_s=0.0), duration_s=20.0, seed=1)
    )
    with pytest.raises(StillPoseError, match="moved"):
        process_session(res.streams, TrackerConfig())


def test_missing_sensor_is_refused(protocol) -> None:
    with pytest.raises(ValueError, match="lower"):
        process_session({"upper": protocol.streams["upper"]}, TrackerConfig())


def test_packet_loss_gives_finite_positions() -> None:
    res = simulate(
        SimConfig(movement=MovementSpec(kind="test2"), seed=3,
                  sensors=replace(SensorModel(), packet_loss=0.05, burst_rate_hz=0.2))
    )  # fmt: skip
    out = process_session(res.streams, TrackerConfig())
    assert np.all(np.isfinite(out.wrist))
    _, w = errors_cm(res, out)
    assert w < 2.0


def test_absurd_lengths_are_refused() -> None:
    with pytest.raises(ValueError, match="plausible"):
        TrackerConfig(upper_length_m=3.0)


def test_per_sensor_filters_run_in_batch_only(protocol) -> None:
    out = process_session(protocol.streams, TrackerConfig(filter="vqf"))
    assert np.all(np.isfinite(out.elbow))
    with pytest.raises(ValueError, match="files only"):
        ArmTracker(TrackerConfig(filter="vqf"))


def test_empty_stream_is_refused() -> None:
    empty = SensorStream(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError):
        process_session({"upper": empty, "lower": empty}, TrackerConfig())


def test_shaking_without_turning_during_the_still_pose_is_named() -> None:
    """A person swaying on the spot: the gyro sees nothing, the accelerometer does."""
    res = simulate(
        SimConfig(
            movement=MovementSpec(kind="still", sway_deg=0.0),
            duration_s=15.0,
            seed=1,
            shoulder_rms_m=0.03,
            shoulder_from_s=0.0,
        )
    )
    with pytest.raises(StillPoseError, match=r"moved .*acceleration spread"):
        process_session(res.streams, TrackerConfig())


def test_released_inputs_track_the_same_and_are_let_go(protocol) -> None:
    import gc
    import weakref

    kept = process_session(protocol.streams, TrackerConfig())
    streams = {k: SensorStream(s.t.copy(), s.acc.copy(), s.gyr.copy(), s.mag.copy())
               for k, s in protocol.streams.items()}  # fmt: skip
    acc_ref = weakref.ref(streams["upper"].acc)
    given = process_session(streams, TrackerConfig(), release_inputs=True)
    assert streams == {}
    gc.collect()
    assert acc_ref() is None, "the readings handed over are still held"
    for name in ("t", "elbow", "wrist", "q_upper", "q_lower", "step_flags"):
        assert np.array_equal(getattr(given, name), getattr(kept, name)), name
