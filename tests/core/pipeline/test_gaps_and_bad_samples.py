"""Tracking that holds up: single bad samples skipped and counted, gaps coasted over their
real duration and re-acquired, the same in the live and the batch path."""

from __future__ import annotations

import numpy as np
import pytest

from tests.stream_cuts import cut
from threedarm_gui.core import ekf_layout as lay
from threedarm_gui.core.pipeline import ArmTracker, ProcessResult, TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.validity import Validity, sample_validity
from threedarm_gui.sim import MovementSpec, SimConfig, merge_samples, simulate


@pytest.fixture(scope="module")
def session():
    return simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=45.0, seed=1))


@pytest.fixture(scope="module")
def baseline(session) -> ProcessResult:
    return process_session(session.streams, TrackerConfig())


def wrist_err_cm(res, out: ProcessResult, t0: float, t1: float) -> float:
    sel = (out.t >= t0) & (out.t < t1)
    truth = res.truth.at(out.t[sel])
    return float(np.linalg.norm(out.wrist[sel] - truth.wrist, axis=1).mean() * 100)


def with_bad_sample(s: SensorStream, t: float, field: str, value: object) -> SensorStream:
    out = SensorStream(s.t, s.acc.copy(), s.gyr.copy(), s.mag.copy(), dict(s.extra))
    i = int(np.searchsorted(s.t, t))
    getattr(out, field)[i] = value
    return out


BAD = [
    ("mag", 0.0),  # a magnetometer not polled yet
    ("gyr", np.nan),
    ("gyr", [35.0, 0.0, 0.0]),  # beyond ±2000 °/s
    ("acc", 1e200),
    ("mag", np.inf),
]


@pytest.mark.parametrize("sensor", ["upper", "lower"])
@pytest.mark.parametrize(("field", "value"), BAD)
def test_a_bad_sample_is_skipped_and_counted(session, baseline, sensor, field, value) -> None:
    streams = dict(session.streams)
    streams[sensor] = with_bad_sample(streams[sensor], 30.0, field, value)
    out = process_session(streams, TrackerConfig())
    for a in (out.elbow, out.wrist, out.q_upper, out.q_lower):
        assert np.all(np.isfinite(a))
    hit = np.flatnonzero(out.outlier)
    assert hit.size == 1 and abs(out.t[hit[0]] - 30.0) < 0.02
    before = wrist_err_cm(session, baseline, 30.0, 45.0)
    after = wrist_err_cm(session, out, 30.0, 45.0)
    assert after < 2.0 * before + 0.1, (before, after)


@pytest.mark.parametrize("sensor", ["upper", "lower"])
def test_a_one_second_gap_is_coasted_and_reacquired(session, baseline, sensor) -> None:
    streams = dict(session.streams)
    streams[sensor] = cut(streams[sensor], 30.0, 31.0)
    out = process_session(streams, TrackerConfig())
    assert np.all(np.isfinite(out.wrist))
    flags = out.step_flags
    in_gap = (out.t > 30.1) & (out.t < 30.9)
    # The other sensor goes on: its rows are there (on the forearm's times in an upper gap)
    # with only the missing sensor's segment coasting.
    assert in_gap.sum() > 50
    coast = lay.STEP_COAST_L if sensor == "lower" else lay.STEP_COAST_U
    assert np.all(flags[in_gap] & coast)
    assert not np.any(flags & lay.STEP_GAP)
    # Back near the no-gap error within 2 s (a single step over the gap, or a held
    # forearm sample, left errors of 20 cm and more for 10 s and longer).
    no_gap = wrist_err_cm(session, baseline, 33.0, 45.0)
    assert wrist_err_cm(session, out, 33.0, 45.0) < 2.0 * no_gap + 1.0, no_gap


def test_live_and_batch_agree_with_gaps_and_bad_samples(session) -> None:
    streams = dict(session.streams)
    streams["lower"] = with_bad_sample(cut(streams["lower"], 20.0, 20.5), 25.0, "mag", 0.0)
    streams["upper"] = with_bad_sample(cut(streams["upper"], 30.0, 30.8), 35.0, "gyr", np.nan)
    streams = {k: cut(cut(v, 36.0, 36.4), 38.0, 45.0) for k, v in streams.items()}
    cfg = TrackerConfig()
    # The batch path's only extra is the outage smoothing, which needs the future.
    batch = process_session(streams, TrackerConfig(smooth_outages=False))
    tracker = ArmTracker(cfg)
    poses = []
    for s in merge_samples(streams):
        poses += tracker.push(s)
    poses += tracker.flush()
    assert len(poses) == len(batch)
    live_wrist = np.array([p.wrist for p in poses])
    np.testing.assert_allclose(live_wrist, batch.wrist, atol=1e-9)
    np.testing.assert_array_equal([p.step_flags for p in poses], batch.step_flags)
    np.testing.assert_array_equal([p.outlier for p in poses], batch.outlier)
    assert batch.outlier.sum() == 2
    # With it, only the rows where a segment coasted or re-acquired change.
    smoothed = process_session(streams, cfg)
    np.testing.assert_array_equal(smoothed.step_flags, batch.step_flags)
    uncertain = (batch.step_flags & (lay.STEP_COAST_U | lay.STEP_COAST_L
                                     | lay.STEP_REACQ_U | lay.STEP_REACQ_L)) != 0  # fmt: skip
    np.testing.assert_allclose(smoothed.wrist[~uncertain], live_wrist[~uncertain], atol=1e-9)
    assert np.abs(smoothed.wrist[uncertain] - live_wrist[uncertain]).max() > 1e-3
    flags = batch.step_flags
    assert np.any(flags & lay.STEP_GAP) and np.any(flags & lay.STEP_COAST_L)
    # The upper gap has rows of its own, on the forearm's times, as live.
    in_upper_gap = (batch.t > 30.05) & (batch.t < 30.75)
    assert in_upper_gap.sum() > 50 and np.all(flags[in_upper_gap] & lay.STEP_COAST_U)


def test_forearm_is_not_interpolated_across_a_gap(session) -> None:
    from threedarm_gui.core.pipeline import pair_streams

    lower = cut(session.streams["lower"], 10.0, 10.2)
    ps = pair_streams(session.streams["upper"], lower, max_interp_s=0.06)
    i = int(np.searchsorted(lower.t, 10.0))
    inside = (ps.t > lower.t[i - 1]) & (ps.t < lower.t[i])  # between the gap's two samples
    assert np.all(np.isnan(ps.gyr_l[inside]))
    assert np.all(np.isfinite(ps.gyr_l[~inside]))


def test_replay_from_the_saved_calibration_gives_the_same_output(session, baseline) -> None:
    import json

    from threedarm_gui.core.body_calibration import BodyCalibration

    saved = json.loads(json.dumps(baseline.calibration.to_json()))  # as in a sidecar
    calib = BodyCalibration.from_json(saved)
    assert calib.still_field_lower_uT is not None  # the hard-iron fit needs these
    replay = process_session(session.streams, TrackerConfig(calibration=calib))
    np.testing.assert_allclose(replay.wrist, baseline.wrist, atol=1e-9)
    np.testing.assert_allclose(replay.q_lower, baseline.q_lower, atol=1e-9)


def angle_err_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    dot = np.abs(np.sum(q_est * q_true, axis=1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def test_the_forearm_keeps_tracking_through_an_upper_sensor_outage(session, baseline) -> None:
    streams = dict(session.streams)
    streams["upper"] = cut(streams["upper"], 30.0, 31.5)
    out = process_session(streams, TrackerConfig())
    in_gap = (out.t > 30.05) & (out.t < 31.45)
    # Rows on the forearm's times, the upper arm coasting, the forearm measured: its
    # orientation stays as good as without the outage.
    assert in_gap.sum() > 100
    assert np.all(out.step_flags[in_gap] & lay.STEP_COAST_U)
    assert not np.any(out.step_flags[in_gap] & lay.STEP_COAST_L)
    truth = session.truth.at(out.t[in_gap])
    err = angle_err_deg(out.q_lower[in_gap], truth.q_lower_gb)
    ref = baseline.t[(baseline.t > 30.05) & (baseline.t < 31.45)]
    ref_err = angle_err_deg(
        baseline.q_lower[np.isin(baseline.t, ref)], session.truth.at(ref).q_lower_gb
    )
    assert err.max() < 3.0 * ref_err.max() + 1.0, (err.max(), ref_err.max())


@pytest.mark.parametrize("sensor", ["upper", "lower"])
def test_after_a_five_second_gap_the_error_is_back_within_twice_the_no_gap_error(
    session, baseline, sensor
) -> None:
    streams = dict(session.streams)
    streams[sensor] = cut(streams[sensor], 25.0, 30.0)
    out = process_session(streams, TrackerConfig())
    assert np.all(np.isfinite(out.wrist))
    # Outside the gap and the 2 s it may take to re-acquire: within 2x of the same session
    # without the gap (a heading restarted from one accelerometer sample of a moving arm,
    # or the forearm dropped with the upper sensor, left 4-40x).
    assert wrist_err_cm(session, out, 10.0, 25.0) < 2.0 * wrist_err_cm(
        session, baseline, 10.0, 25.0
    )
    no_gap = wrist_err_cm(session, baseline, 32.0, 45.0)
    assert wrist_err_cm(session, out, 32.0, 45.0) < 2.0 * no_gap, no_gap
    # The samples after the gap count as re-acquiring until the filter has settled, then
    # as ok; the ok ones are within 2x of the session without the gap (before the settling
    # mark, 'ok' came 0.3 s after the gap with errors up to 90x for another 1-2 s).
    v = sample_validity(out.step_flags, out.outlier)
    after = out.t >= 30.0
    assert v[after & (v != Validity.COASTING)][0] == Validity.REACQUIRING
    t_ok = float(out.t[after & (v == Validity.OK)][0])
    assert t_ok < 30.0 + 3.0, t_ok
    ok_after = after & (v == Validity.OK)
    truth = session.truth.at(out.t[ok_after])
    err = np.linalg.norm(out.wrist[ok_after] - truth.wrist, axis=1).mean() * 100
    assert err < 2.0 * wrist_err_cm(session, baseline, t_ok, 45.0), (err, t_ok)
