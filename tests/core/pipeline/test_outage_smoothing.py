"""Files: each outage smoothed with the EKF run backwards in time."""

from __future__ import annotations

import numpy as np
import pytest

from tests.stream_cuts import angle_deg, cut
from threedarm_gui.core import ekf_layout as lay
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.outage_smoothing import (
    BURN_IN_S,
    backward_kernel_vectors,
    backward_run,
    outage_windows,
)
from threedarm_gui.core.pipeline import (
    TrackerConfig,
    _EkfRunner,
    _rate_from,
    pair_streams,
    process_session,
)
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, SimConfig, simulate


@pytest.fixture(scope="module")
def session():
    return simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=45.0, seed=2))


def test_windows_run_from_each_outage_to_seconds_after_it_and_merge() -> None:
    t = np.arange(0.0, 40.0, 0.01)
    flags = np.zeros(len(t), dtype=np.int64)
    flags[:5] = lay.STEP_NOT_INIT | lay.STEP_COAST_U | lay.STEP_COAST_L  # the start: none
    flags[(t >= 5.0) & (t < 6.0)] = lay.STEP_COAST_L
    flags[(t >= 8.0) & (t < 8.5)] = lay.STEP_COAST_U  # within the first's window: merged
    flags[(t >= 20.0) & (t < 20.2)] = lay.STEP_COAST_U
    flags[t >= 39.0] = lay.STEP_COAST_L  # the session ends in it: nothing to run back from
    after_s = ArmEkfParams().settle_max_s
    w = outage_windows(t, flags, after_s)
    assert len(w) == 2
    (a0, b0), (a1, b1) = w
    assert t[a0] == pytest.approx(5.0) and t[a1] == pytest.approx(20.0)
    assert t[b0] == pytest.approx(8.49 + after_s + BURN_IN_S, abs=0.011)
    assert t[b1] == pytest.approx(20.19 + after_s + BURN_IN_S, abs=0.011)


def test_the_ekf_run_backwards_tracks_as_well_as_forwards(session) -> None:
    """Time reversal (rates negated, gyro biases negated, rows reversed) is exact physics:
    run back over 25 s of free movement from the forward run's last state, the backward run
    is as accurate as the forward one."""
    cfg = tracking_setup(session.streams, TrackerConfig()).config
    cal = cfg.calibration
    ps = pair_streams(session.streams["upper"], session.streams["lower"], cfg.max_interp_s)
    runner = _EkfRunner(cal, cfg.ekf_params(), _rate_from(ps.t[:200]))
    fwd, _ = runner.run(ps)
    var = np.full((len(ps.t), 2), 1e-4, dtype=np.float32)
    first, last = (int(np.searchsorted(ps.t, s)) for s in (15.0, 44.5))
    vectors = backward_kernel_vectors(runner.calib_vec, runner.params_vec, runner.aux)
    back, var_b = backward_run(ps, first, last, fwd[last], var[last], vectors)
    assert back.shape == (last - first + 1, 8) and np.all(np.isfinite(var_b))
    truth = session.truth.at(ps.t[first : last + 1])
    use = ps.t[first : last + 1] < 40.0  # the backward run has had 4.5 s to forget its start
    for cols, q_true in ((slice(0, 4), truth.q_upper_gb), (slice(4, 8), truth.q_lower_gb)):
        e_fwd = angle_deg(fwd[first : last + 1, cols], q_true)[use].mean()
        e_back = angle_deg(back[:, cols], q_true)[use].mean()
        assert e_back < 1.5 * e_fwd + 0.3, (e_fwd, e_back)


STARTS = (18.0, 24.0, 30.0, 36.0)  # s, four outages of 0.8 s in the free movement
LENGTH_S = 0.8


@pytest.mark.parametrize("sensor", ["upper", "lower"])
def test_outages_are_smoothed_from_both_ends(session, sensor) -> None:
    streams = dict(session.streams)
    for a in STARTS:
        streams[sensor] = cut(streams[sensor], a, a + LENGTH_S)
    cfg = tracking_setup(streams, TrackerConfig()).config
    smoothed = process_session(streams, cfg)
    coasted = process_session(streams, TrackerConfig(**{**cfg.__dict__, "smooth_outages": False}))
    np.testing.assert_array_equal(smoothed.t, coasted.t)

    def wrist_cm(out, after: bool) -> float:
        sel = np.zeros(len(out.t), dtype=bool)
        for a in STARTS:
            t0 = a + LENGTH_S if after else a
            sel |= (out.t >= t0) & (out.t < t0 + (2.5 if after else LENGTH_S))
        truth = session.truth.at(out.t[sel])
        return float(np.linalg.norm(out.wrist[sel] - truth.wrist, axis=1).mean() * 100)

    inside = wrist_cm(smoothed, False), wrist_cm(coasted, False)
    after = wrist_cm(smoothed, True), wrist_cm(coasted, True)
    # Coasting holds the pose of the outage's start (17-19 cm here); the blend of the two
    # runs goes from one end to the other (4-5 cm), and after the outage the backward run
    # has settled where the forward one is still settling.
    assert inside[0] < 0.5 * inside[1], inside
    assert after[0] < after[1], after
