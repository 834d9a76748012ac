"""The forearm sensor's clock offset: kept in the calibration (and its JSON, old files
reading as none), found by the swing calibration and by the aligned mode's elbow-hinge
refinement with the right sign, and removed by the tracker the same way live and batch."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from threedarm_gui.core.aligned_refinement import aligned_calibration
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.pipeline import ArmTracker, ProcessResult, TrackerConfig, process_session
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.swing_calibration import calibrate_swing
from threedarm_gui.sim import MovementSpec, SimConfig, SimResult, merge_samples, simulate

#: Forearm stamps this much later than the upper sensor's for the same instant (s).
LAG_S = 0.04


@pytest.fixture(scope="module")
def swing_session() -> SimResult:
    cfg = SimConfig(movement=MovementSpec(kind="swing", free_after=True), duration_s=45.0, seed=4)
    return simulate(cfg)


def late(s: SensorStream, lag_s: float) -> SensorStream:
    return dataclasses.replace(s, t=s.t + lag_s)


def wrist_err_cm(res: SimResult, out: ProcessResult) -> float:
    assert res.truth is not None
    truth = res.truth.at(out.t)
    sel = truth.phase == "moving"
    return float(np.linalg.norm(out.wrist[sel] - truth.wrist[sel], axis=1).mean() * 100)


def track(streams: dict[str, SensorStream], calib: BodyCalibration) -> ProcessResult:
    return process_session(
        streams,
        TrackerConfig(
            upper_length_m=calib.upper_length_m,
            lower_length_m=calib.lower_length_m,
            calibration=calib,
        ),
    )


def test_the_swing_finds_the_offset_and_the_tracker_removes_it(swing_session) -> None:
    plain = calibrate_swing(swing_session.streams)
    assert plain.ok and plain.calibration is not None
    assert abs(plain.calibration.lower_time_offset_s) < 0.003
    streams = {
        UPPER: swing_session.streams[UPPER],
        LOWER: late(swing_session.streams[LOWER], LAG_S),
    }
    r = calibrate_swing(streams)
    assert r.ok and r.calibration is not None
    assert r.report.by_name("clock_offset").passed
    # Sign: forearm stamp − upper stamp.
    assert abs(r.calibration.lower_time_offset_s - LAG_S) < 0.003
    no_lag = wrist_err_cm(swing_session, track(swing_session.streams, plain.calibration))
    removed = wrist_err_cm(swing_session, track(streams, r.calibration))
    kept = track(streams, dataclasses.replace(r.calibration, lower_time_offset_s=0.0))
    not_removed = wrist_err_cm(swing_session, kept)
    assert removed < no_lag + 0.1, (no_lag, removed)
    assert not_removed > removed + 0.5, (removed, not_removed)


@pytest.fixture(scope="module")
def free_session() -> SimResult:
    """The aligned protocol: 10 s still pose, then free movement with the elbow."""
    return simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=50.0, seed=5))


@pytest.mark.parametrize("lag_s", [0.025, -0.015])
def test_aligned_mode_finds_the_offset_from_the_elbow_and_the_wrist_gains(
    free_session, lag_s
) -> None:
    c = free_session.config
    lengths = {"upper_length_m": c.upper_length_m, "lower_length_m": c.lower_length_m}
    plain, report0 = aligned_calibration(free_session.streams, **lengths)
    assert report0.ok and abs(report0.lower_time_offset_s) < 0.003
    streams = {UPPER: free_session.streams[UPPER], LOWER: late(free_session.streams[LOWER], lag_s)}
    cal, report = aligned_calibration(streams, **lengths)
    assert report.ok, report.reason
    assert report.lag_applied and report.lower_time_offset_std_s < 0.004
    assert abs(cal.lower_time_offset_s - lag_s) < 0.003  # forearm stamp − upper stamp
    found = wrist_err_cm(free_session, track(streams, cal))
    ignored = wrist_err_cm(
        free_session, track(streams, dataclasses.replace(cal, lower_time_offset_s=0.0))
    )
    no_lag = wrist_err_cm(free_session, track(free_session.streams, plain))
    assert found < no_lag + 0.1, (no_lag, found)
    assert ignored > found + 0.2, (found, ignored)


def test_the_output_stays_on_the_upper_sensors_time_line(swing_session) -> None:
    streams = {
        UPPER: swing_session.streams[UPPER],
        LOWER: late(swing_session.streams[LOWER], LAG_S),
    }
    cal = calibrate_swing(swing_session.streams).calibration
    assert cal is not None
    out = track(streams, dataclasses.replace(cal, lower_time_offset_s=LAG_S))
    np.testing.assert_array_equal(out.t, streams[UPPER].t)


@pytest.mark.parametrize("lag_s", [LAG_S, -0.03])
def test_live_and_batch_agree_with_a_clock_offset(swing_session, lag_s) -> None:
    streams = {
        UPPER: swing_session.streams[UPPER],
        LOWER: late(swing_session.streams[LOWER], lag_s),
    }
    cal = calibrate_swing(swing_session.streams).calibration
    assert cal is not None
    cfg = TrackerConfig(calibration=dataclasses.replace(cal, lower_time_offset_s=lag_s))
    batch = process_session(streams, cfg)
    tracker = ArmTracker(cfg)
    poses = []
    for s in merge_samples(streams):  # in the order the stamps say, as they would arrive
        poses += tracker.push(s)
    poses += tracker.flush()
    assert len(poses) == len(batch)
    np.testing.assert_array_equal([p.t for p in poses], batch.t)
    np.testing.assert_allclose(np.array([p.wrist for p in poses]), batch.wrist, atol=1e-9)
    np.testing.assert_array_equal([p.step_flags for p in poses], batch.step_flags)
    # The shift was applied: tracking with the offset ignored gives other wrists.
    ignored = process_session(streams, TrackerConfig(calibration=cal))
    same_t = np.isin(ignored.t, batch.t)
    assert np.abs(ignored.wrist[same_t] - batch.wrist[np.isin(batch.t, ignored.t)]).max() > 1e-3


def test_the_offset_is_saved_and_old_files_read_as_none(swing_session) -> None:
    cal = calibrate_swing(swing_session.streams).calibration
    assert cal is not None
    cal = dataclasses.replace(cal, lower_time_offset_s=-0.0371)
    saved = json.loads(json.dumps(cal.to_json()))  # as in a sidecar or OUT.json
    assert saved["lower_time_offset_s"] == -0.0371
    assert BodyCalibration.from_json(saved).lower_time_offset_s == -0.0371
    del saved["lower_time_offset_s"]  # a calibration saved before the key existed
    assert BodyCalibration.from_json(saved).lower_time_offset_s == 0.0
    saved["lower_time_offset_s"] = float("nan")
    with pytest.raises(ValueError, match="lower_time_offset_s"):
        BodyCalibration.from_json(saved)


@pytest.mark.parametrize("lag_s", [0.025, -0.015])
def test_an_offset_found_live_is_applied_mid_stream_without_a_jump_back(
    free_session, lag_s
) -> None:
    # Live, the aligned refinement's offset arrives while tracking: forearm samples from
    # then on are shifted, which must not reorder or drop poses.
    c = free_session.config
    streams = {UPPER: free_session.streams[UPPER], LOWER: late(free_session.streams[LOWER], lag_s)}
    cal, _ = aligned_calibration(
        streams, upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m
    )
    assert abs(cal.lower_time_offset_s - lag_s) < 0.003
    tracker = ArmTracker(TrackerConfig(calibration=dataclasses.replace(cal, lower_time_offset_s=0)))
    samples = merge_samples(streams)
    poses = []
    for i, s in enumerate(samples):
        if i == len(samples) // 2:
            tracker.update_calibration(cal)
        poses += tracker.push(s)
    poses += tracker.flush()
    t = np.array([p.t for p in poses])
    assert len(poses) == len(streams[UPPER])
    assert np.all(np.diff(t) > 0)
    assert np.isfinite(np.array([p.wrist for p in poses])).all()
