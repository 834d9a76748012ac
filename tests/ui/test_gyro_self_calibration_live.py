"""Live gyro self-calibration: the samples after the tracker's still pose, fed as the live
session's listener gets them, give the same gyro matrices as ``threedarm process`` finds
in the file, and the app's calibration takes them over (and keeps them when the headings
are refined after them)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from tests.fake_live_session import FakeLive, FakeSession, run_on_datasheet_sensors
from tests.live_samples import live_samples
from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.gyro_self_calibration import (
    MODEL_ERROR,
    GyroSelfCalibrator,
    self_calibrate_gyros,
)
from threedarm_gui.core.samples import ImuSample
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.ui.elbow_refinement_live import LiveElbowRefinement

STILL_S = 10.0


def _imu_session() -> tuple[Any, list[ImuSample]]:
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), seed=103, duration_s=STILL_S + 60.0,
        realism=Realism(("imu",)),
    )  # fmt: skip
    res = simulate(cfg)
    samples = live_samples(res.streams)
    return (cfg, res), samples


def test_live_samples_give_the_files_gyro_matrices(qtbot: Any) -> None:
    (cfg, res), samples = _imu_session()
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )
    t_still_end = samples[0].t + STILL_S
    # As `threedarm process` fits: on the accelerometers' corrected readings (the forearm's
    # fit against the elbow, its second opinion, reads them).
    corrected, _ = accel_corrected_streams(res.streams, set())
    file_cal, _ = self_calibrate_gyros(cal0, corrected, t_still_end, STILL_S)
    assert file_cal.gyro_matrix_upper is not None and file_cal.gyro_matrix_lower is not None
    session = FakeSession()
    live = LiveElbowRefinement(session, poll_ms=10)
    session.send([s for s in samples if s.t < t_still_end])  # only the pre-roll is kept
    live.start(cal0)
    assert live.gyro_active
    with qtbot.waitSignal(live.gyro_calibrated, timeout=60000) as blocker:
        session.send([s for s in samples if s.t >= t_still_end])
    matrices, report = blocker.args
    assert set(matrices) == {"gyro_matrix_upper", "gyro_matrix_lower"}
    for name in ("upper", "lower"):
        # The live fit stops at the first significant result: fewer windows than the file's.
        m = matrices[f"gyro_matrix_{name}"]
        assert np.abs(m - file_cal.gyro_matrix(name)).max() < 0.004
        assert report[name]["applied"] and report[name]["matrix"] == m.tolist()
    qtbot.waitUntil(lambda: not live.gyro_active, timeout=5000)
    live.close()


def test_sensors_with_an_imu_calibration_are_left_to_it() -> None:
    (cfg, res), _ = _imu_session()
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )
    cal = GyroSelfCalibrator(cal0, imu_calibrated={"upper", "lower"})
    assert cal.done and not cal.matrices
    given = dataclasses.replace(cal0, gyro_matrix_upper=np.eye(3))
    one = GyroSelfCalibrator(given, imu_calibrated={"lower"})
    assert one.done
    live = LiveElbowRefinement(FakeSession({"upper": object(), "lower": object()}), poll_ms=10)
    live.start(cal0)
    assert not live.gyro_active
    live.close()


def test_the_app_takes_the_matrices_and_keeps_them_through_a_heading_refinement(
    qtbot: Any,
) -> None:
    from threedarm_gui.ui.calibration_state import GYRO_KEY, CalibrationState

    (cfg, res), _ = _imu_session()
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )

    live = FakeLive()
    state = CalibrationState(live, lambda cal: lambda: None)  # type: ignore[arg-type,return-value]
    state.calibration = cal0
    m = np.diag([1.02, 0.98, 1.01])
    notices: list[str] = []
    state.notice.connect(notices.append)
    report = {"upper": {"applied": True, "max_deviation_pct": 2.0}, "lower": {"applied": False}}
    state._on_gyro_calibrated({"gyro_matrix_upper": m}, report)
    assert live.updates[-1].gyro_matrix_upper is m and state.quality[GYRO_KEY] == report
    assert notices[-1].endswith("upper arm 2.0 %.")
    refined = dataclasses.replace(cal0, lower_heading_offset_rad=0.1)
    state._on_heading_refined(refined, {"heading_correction_deg": 1.0, "relative_heading_deg": 2.0})
    assert live.updates[-1].gyro_matrix_upper is m
    assert live.updates[-1].lower_heading_offset_rad == 0.1
    state.refinement.close()


def test_the_app_finds_the_gyro_errors_of_simulated_datasheet_sensors(
    window: Any, loop: Any, monkeypatch: Any
) -> None:
    """The main window on simulated sensors with MPU-9250 datasheet errors: after the
    tracker's own still pose the person moves freely; the gyro matrices reach the running
    tracker's calibration and come close to the inverse of the simulator's true errors."""
    run_on_datasheet_sensors(
        window, loop, monkeypatch,
        lambda: (
            window.calibration is not None
            and window.calibration.gyro_matrix_upper is not None
            and window.calibration.gyro_matrix_lower is not None
        ),
        "the gyro matrices", 90,
    )  # fmt: skip
    cal = window.calibration
    sim = window.sim_arm._sim
    report = window.calibration_quality["gyro_self_calibration"]
    for name in ("upper", "lower"):
        true = np.linalg.inv(sim.placements[name].gyro_t)
        err = cal.gyro_matrix(name) - true
        # The live fit stops at the first significant one (15 s of motion on), on samples
        # from wherever the calibration reached the app: its own standard errors size it.
        sigma = np.hypot(np.array(report[name]["matrix_std"], dtype=float), MODEL_ERROR)
        assert np.all(np.abs(err) < 4.0 * sigma), (name, err / sigma)
        # ... and it removes most of the error.
        assert np.linalg.norm(err) < 0.4 * np.linalg.norm(np.eye(3) - true), name
    assert any(n.startswith("Gyro scale errors found") for n in window.notices), window.notices
    assert window.calibration_quality["gyro_self_calibration"]["upper"]["applied"]
    assert not window.errors, window.errors


def test_near_a_magnet_the_gyros_are_fitted_against_gravity_and_the_elbow_after_the_accelerometers(
    qtbot: Any,
) -> None:
    # Datasheet errors and a dipole: the field is not uniform, so the upper gyro is fitted
    # against gravity and the forearm's against the upper one through the elbow, on readings
    # corrected by the accelerometers' own live fit (which comes a minute in).
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), seed=109, duration_s=STILL_S + 100.0,
        realism=Realism(("imu", "dipole")),
    )  # fmt: skip
    res = simulate(cfg)
    samples = live_samples(res.streams)
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )
    t_still_end = samples[0].t + STILL_S
    corrected, _ = accel_corrected_streams(res.streams, set())
    file_cal, file_report = self_calibrate_gyros(cal0, corrected, t_still_end, STILL_S)
    assert file_report.fits["upper"].reference == "gravity"
    assert file_report.fits["lower"].reference == "elbow"
    session = FakeSession()
    live = LiveElbowRefinement(session, poll_ms=10)
    session.send([s for s in samples if s.t < t_still_end])
    live.start(cal0)
    with qtbot.waitSignal(live.gyro_calibrated, timeout=120000) as blocker:
        session.send([s for s in samples if s.t >= t_still_end])
    matrices, report = blocker.args
    assert set(matrices) == {"gyro_matrix_upper", "gyro_matrix_lower"}, report
    for name, reference in (("upper", "gravity"), ("lower", "elbow")):
        assert report[name]["reference"] == reference and report[name]["applied"]
        diff = np.abs(matrices[f"gyro_matrix_{name}"] - file_cal.gyro_matrix(name)).max()
        print(f"{name}: live against file, largest entry {diff:.5f}")
        assert diff < 0.004, (name, diff)
    live.close()
