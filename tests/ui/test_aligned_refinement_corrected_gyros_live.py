"""Live aligned refinement on the self-calibrated gyros, as in a file
(``core.tracking_setup.refined_again``). With MPU-9250 datasheet gyro errors the hinge fit
on the raw gyros rarely pins the elbow axis down (it refined on 1 of 10 such sessions
tried); once the live gyro matrices are known, the running refiner fits on the corrected
gyros and refines, and the wrist error drops; a refinement accepted before the matrices is
fitted again on its own samples turned by them."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from tests.fake_live_session import FakeSession
from tests.live_samples import live_samples
from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.aligned_refinement import AlignedHeadingRefiner
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.ui.elbow_refinement_live import LiveElbowRefinement

STILL_S = 10.0
#: From this time on (s after the still pose) the wrist errors are compared.
COMPARE_FROM_S = 40.0


def _session(effects: tuple[str, ...], seed: int) -> tuple[SimConfig, Any, dict, Any]:
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=STILL_S + 115.0, seed=seed,
        sensors=SensorModel(), realism=Realism(effects),
    )  # fmt: skip
    res = simulate(cfg)
    # The accelerometers' own fit comes first in the app too (and reads the same data).
    streams, _ = accel_corrected_streams(res.streams, set())
    cal0 = align_from_still_pose(
        streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )
    return cfg, res, streams, cal0


def _wrist_error_cm(cfg: SimConfig, res: Any, streams: dict, cal: Any) -> float:
    """Mean wrist error (cm) against the truth from COMPARE_FROM_S after the still pose."""
    tc = TrackerConfig(upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m,
                       side=cfg.side, calibration=cal)  # fmt: skip
    out = process_session(streams, tc)
    truth = res.truth.at(out.t)  # no clock effect in these sessions: one time base
    use = out.t >= out.t[0] + STILL_S + COMPARE_FROM_S
    return float(100 * np.mean(np.linalg.norm(out.wrist[use] - truth.wrist[use], axis=1)))


def test_the_running_refiner_fits_on_the_corrected_gyros_once_they_are_known(qtbot: Any) -> None:
    cfg, res, streams, cal0 = _session(("imu", "strap"), 314)
    samples = live_samples(streams)
    t_still_end = samples[0].t + STILL_S
    session = FakeSession()
    live = LiveElbowRefinement(session, poll_ms=10)
    events: list[tuple[str, Any]] = []
    live.refined.connect(lambda cal, rep: events.append(("refined", cal)))
    live.gyro_calibrated.connect(lambda m, rep: events.append(("gyro", m)))
    session.send([s for s in samples if s.t < t_still_end])
    live.start(cal0)
    rest = [s for s in samples if s.t >= t_still_end]
    for k in range(0, len(rest), 100):  # a second at a time, as the sensors send them
        session.send(rest[k : k + 100])
        qtbot.waitUntil(lambda: live.idle and not live._pending, timeout=30000)
        if any(e == "refined" for e, _ in events):
            break
    kinds = [e for e, _ in events]
    assert kinds[:2] == ["gyro", "refined"], kinds
    matrices, refined = events[0][1], events[1][1]
    # The app's calibration: the refined one with the matrices (CalibrationState adds them).
    plain = _wrist_error_cm(cfg, res, streams, dataclasses.replace(cal0, **matrices))
    better = _wrist_error_cm(cfg, res, streams, dataclasses.replace(refined, **matrices))
    print(f"wrist {plain:.2f} cm with the still pose, {better:.2f} cm refined")
    assert better < 0.7 * plain
    live.close()


def _refined_on_raw(seed: int) -> tuple[AlignedHeadingRefiner, list[Any], float]:
    _, _, streams, cal0 = _session(("strap",), seed)
    samples = live_samples(streams)
    t_still_end = samples[0].t + STILL_S
    refiner = AlignedHeadingRefiner(cal0)
    for s in samples:
        if s.t >= t_still_end - 2.0:
            refiner.push(s)
    assert refiner.status.state == "refined" and refiner.report is not None
    return refiner, samples, refiner.report.heading_correction_deg


def test_a_refinement_accepted_before_the_matrices_is_fitted_again_on_them() -> None:
    refiner, _, first = _refined_on_raw(309)
    identity = {"upper": np.eye(3), "lower": np.eye(3)}
    assert refiner.use_gyro_matrices(identity)  # the same samples, unturned: the same fit
    assert refiner.report is not None and refiner.report.heading_correction_deg == first
    assert not refiner.use_gyro_matrices(identity)  # once
    refiner, _, first = _refined_on_raw(309)
    assert refiner.use_gyro_matrices({"upper": np.diag([1.004, 0.997, 1.002])})
    assert refiner.report is not None and refiner.report.heading_correction_deg != first
    # A matrix that makes the fit refuse keeps the earlier refinement.
    refiner, _, first = _refined_on_raw(309)
    kept = refiner.calibration
    assert not refiner.use_gyro_matrices({"upper": np.diag([1.03, 0.97, 1.02])})
    assert refiner.calibration is kept


def test_the_live_refinement_refits_an_earlier_one_and_says_so(qtbot: Any) -> None:
    _, _, streams, cal0 = _session(("strap",), 309)
    samples = live_samples(streams)
    t_still_end = samples[0].t + STILL_S
    session = FakeSession()
    live = LiveElbowRefinement(session, poll_ms=10)
    refined: list[dict] = []
    live.refined.connect(lambda cal, rep: refined.append(rep))
    session.send([s for s in samples if s.t < t_still_end])
    live.start(cal0)
    session.send([s for s in samples if s.t >= t_still_end])
    qtbot.waitUntil(lambda: len(refined) == 1, timeout=60000)
    # The matrices arrive after the refinement (as the live gyro fit would report them).
    live._to_corrected_gyros({"gyro_matrix_upper": np.diag([1.004, 0.997, 1.002])})
    qtbot.waitUntil(lambda: len(refined) == 2, timeout=30000)
    assert refined[1]["heading_correction_deg"] != refined[0]["heading_correction_deg"]
    live.close()
