"""The accelerometer self-calibration live: the refinement's executor fits it on the samples
after a calibration, the calibration state turns the calibration to the corrected readings
(kept through a later heading refinement and gyro fit), and the main window on simulated
sensors with datasheet errors ends up with corrections close to the simulator's truth."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from tests.fake_live_session import FakeLive, FakeSession, run_on_datasheet_sensors
from tests.live_samples import live_samples
from threedarm_gui.core.accel_self_calibration import AccelFit
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.sim.simulate import ArmSimulator
from threedarm_gui.ui.elbow_refinement_live import LiveElbowRefinement

STILL_S = 10.0


def _truth_bias(cfg: SimConfig) -> dict[str, np.ndarray]:
    return {ch.name: ch.constants.accel_bias for ch in ArmSimulator(cfg).channels}


def test_live_samples_give_the_accelerometer_offsets(qtbot: Any) -> None:
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), seed=104, duration_s=STILL_S + 75.0,
        realism=Realism(("imu",)),
    )  # fmt: skip
    res = simulate(cfg)
    samples = live_samples(res.streams)
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )
    t_still_end = samples[0].t + STILL_S
    session = FakeSession()
    live = LiveElbowRefinement(session, poll_ms=10)
    session.send([s for s in samples if s.t < t_still_end])  # only the pre-roll is kept
    live.start(cal0)
    assert live.accel_active
    with qtbot.waitSignal(live.accel_calibrated, timeout=60000) as blocker:
        session.send([s for s in samples if s.t >= t_still_end])
    fits, report = blocker.args
    truth = _truth_bias(cfg)
    assert set(fits) == {"upper", "lower"}
    for name, fit in fits.items():
        assert isinstance(fit, AccelFit) and fit.applied
        assert np.abs(fit.bias_m_s2 - truth[name]).max() < 0.05, (name, fit.bias_m_s2)
        assert report[name]["applied"] and report[name]["bias_m_s2"] == fit.bias_m_s2.tolist()
    qtbot.waitUntil(lambda: not live.accel_active, timeout=5000)
    live.close()


def test_the_state_turns_the_calibration_and_keeps_it_through_later_results() -> None:
    from threedarm_gui.ui.calibration_state import ACCEL_KEY, CalibrationState

    cfg = SimConfig(
        movement=MovementSpec(kind="free"), seed=104, duration_s=30.0, realism=Realism(("imu",))
    )
    res = simulate(cfg)
    cal0 = align_from_still_pose(
        res.streams, upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m
    )

    live = FakeLive()
    state = CalibrationState(live, lambda cal: lambda: None)  # type: ignore[arg-type,return-value]
    state.calibration = cal0
    notices: list[str] = []
    state.notice.connect(notices.append)
    fit = AccelFit(matrix=np.eye(3), bias_m_s2=np.array([0.3, -0.2, 0.1]), applied=True)
    state._on_accel_calibrated({"upper": fit}, {"upper": {"applied": True}})
    turned = live.updates[-1]
    assert turned.accel_corrected("upper") and not turned.accel_corrected("lower")
    assert not np.allclose(turned.upper_sensor_to_segment, cal0.upper_sensor_to_segment)
    assert state.quality is not None and ACCEL_KEY in state.quality
    assert notices[-1] == (
        "Accelerometer offsets found from the arm's motion and removed: upper arm 0.30 m/s²."
    )
    # The gyro fit and a heading refinement that started from the calibration before it
    # keep the correction.
    state._on_gyro_calibrated({"gyro_matrix_upper": np.eye(3)}, {"upper": {"applied": True,
                              "max_deviation_pct": 1.0}})  # fmt: skip
    assert live.updates[-1].accel_corrected("upper")
    refined = dataclasses.replace(cal0, lower_heading_offset_rad=0.1)
    state._on_heading_refined(refined, {"heading_correction_deg": 1.0, "relative_heading_deg": 2.0})
    last = live.updates[-1]
    assert last.accel_corrected("upper") and last.lower_heading_offset_rad != 0.0
    assert np.allclose(last.upper_sensor_to_segment, turned.upper_sensor_to_segment)
    state.refinement.close()


def test_the_app_removes_the_accelerometer_offsets_of_simulated_datasheet_sensors(
    window: Any, loop: Any, monkeypatch: Any
) -> None:
    """The main window on simulated sensors with MPU-9250 datasheet errors: after the
    tracker's own still pose the person moves freely; a minute later the running tracker's
    calibration corrects both accelerometers, close to the simulator's true offsets."""
    run_on_datasheet_sensors(
        window, loop, monkeypatch,
        lambda: (
            window.calibration is not None
            and window.calibration.accel_corrected("upper")
            and window.calibration.accel_corrected("lower")
        ),
        "the accelerometer corrections", 120,
    )  # fmt: skip
    cal = window.calibration
    sim = window.sim_arm._sim
    # The samples the fit gets depend on when its 15 s attempts fall in real time: on an idle
    # machine both offsets came within 0.025 m/s², on a loaded one (a benchmark beside the
    # tests) 0.069. The offsets themselves are 0.2-0.6 m/s².
    for ch in sim.channels:
        err = np.abs(cal.accel_bias(ch.name) - ch.constants.accel_bias).max()
        assert err < 0.08, (ch.name, cal.accel_bias(ch.name), ch.constants.accel_bias)
    assert any(n.startswith("Accelerometer offsets found") for n in window.notices), window.notices
    assert window.calibration_quality["accel_self_calibration"]["upper"]["applied"]
    assert not window.errors, window.errors
