"""What a file's tracking runs before the EKF (``core.tracking_setup``): the aligned
refinement is run again on the gyros the self-calibration corrected, and the calibration
keeps the raw readings' gyro biases and the fitted matrices the tracker applies to them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.aligned_refinement import refined_config
from threedarm_gui.core.pipeline import TrackerConfig
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate


def test_the_refinement_runs_again_on_the_corrected_gyros() -> None:
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=70.0, seed=308, sensors=SensorModel(),
        realism=Realism(("imu", "strap", "clock")),
    )  # fmt: skip
    streams, _ = accel_corrected_streams(simulate(cfg).streams, set())
    base = TrackerConfig(side=cfg.side)
    setup = tracking_setup(streams, base)
    assert setup.gyro is not None and setup.gyro.applied
    cal = setup.config.calibration
    assert cal is not None
    first, _ = refined_config(streams, base)
    assert first.calibration is not None
    # The tracker reads the raw gyro: ω = M (g − b) with b from the raw still pose.
    for name in ("upper", "lower"):
        b = getattr(cal, f"gyro_bias_{name}_rad_s")
        assert np.array_equal(b, getattr(first.calibration, f"gyro_bias_{name}_rad_s"))
        fit = setup.gyro.fits[name]
        if fit.applied:
            assert np.array_equal(cal.gyro_matrix(name), fit.matrix)
    # The refinement is that of the corrected readings (and differs from the first one).
    turned = {
        n: dataclasses.replace(s, gyr=np.asarray(s.gyr) @ cal.gyro_matrix(n).T)
        for n, s in streams.items()
    }
    again, report = refined_config(turned, base)
    assert again.calibration is not None and setup.heading is not None and report is not None
    assert setup.heading.heading_correction_deg == report.heading_correction_deg
    assert cal.lower_time_offset_s == again.calibration.lower_time_offset_s
    assert np.array_equal(cal.lower_sensor_to_segment, again.calibration.lower_sensor_to_segment)
    assert cal.lower_time_offset_s != first.calibration.lower_time_offset_s or not np.array_equal(
        cal.lower_sensor_to_segment, first.calibration.lower_sensor_to_segment
    )


def test_without_a_gyro_correction_the_refinement_runs_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import threedarm_gui.core.tracking_setup as ts

    calls: list[int] = []
    real = ts.refined_config
    monkeypatch.setattr(ts, "refined_config", lambda *a, **k: calls.append(1) or real(*a, **k))
    cfg = SimConfig(movement=MovementSpec(kind="free"), duration_s=40.0, seed=4)
    res = simulate(cfg)
    setup = tracking_setup(res.streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None and not setup.gyro.applied
    assert len(calls) == 1


def test_a_swing_calibrations_lengths_are_found_again_on_the_corrected_gyros() -> None:
    """The lever arms come from |ω|² r: a gyro scale error of a few % makes them a few %
    wrong. On the self-calibrated gyros the swing gives them again; the rotations stay."""
    from threedarm_gui.core.swing_calibration import calibrate_swing

    cfg = SimConfig(
        movement=MovementSpec(kind="swing", free_after=True), duration_s=80.0, seed=312,
        realism=Realism(("imu",)),
    )  # fmt: skip
    streams, _ = accel_corrected_streams(simulate(cfg).streams, set())
    first = calibrate_swing(streams, side=cfg.side)
    c = first.calibration
    assert c is not None
    base = TrackerConfig(
        upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m, side=cfg.side,
        calibration=c,
    )  # fmt: skip
    calls: list[dict] = []

    def again(turned: dict) -> object:
        calls.append(turned)
        r = calibrate_swing(turned, side=cfg.side)
        return r.calibration or r.reason

    setup = tracking_setup(streams, base, swing_again=again)  # type: ignore[arg-type]
    plain = tracking_setup(streams, base)
    assert setup.gyro is not None and setup.gyro.applied and len(calls) == 1
    cal, kept = setup.config.calibration, plain.config.calibration
    assert cal is not None and kept is not None
    # The second run saw the readings turned by the fitted matrices.
    for name in ("upper", "lower"):
        expect = np.asarray(streams[name].gyr) @ cal.gyro_matrix(name).T
        assert np.array_equal(calls[0][name].gyr, expect)
        # Mountings and gyro fields are the first run's.
        for key in ("sensor_to_segment", "gyro_bias"):
            field = f"{name}_{key}" if key == "sensor_to_segment" else f"gyro_bias_{name}_rad_s"
            assert np.array_equal(getattr(cal, field), getattr(kept, field))
    err_before = [abs(kept.upper_length_m - cfg.upper_length_m),
                  abs(kept.lower_length_m - cfg.lower_length_m)]  # fmt: skip
    err_after = [abs(cal.upper_length_m - cfg.upper_length_m),
                 abs(cal.lower_length_m - cfg.lower_length_m)]  # fmt: skip
    assert sum(err_after) < 0.5 * sum(err_before), (err_before, err_after)
    assert max(err_after) < 0.003, (err_before, err_after)
    assert setup.config.upper_length_m == cal.upper_length_m
    rep = setup.swing_lengths
    assert rep is not None and rep["applied"]
    assert rep["upper_length_m"] == kept.upper_length_m
    assert rep["lower_length_m_corrected_gyros"] == cal.lower_length_m


def test_a_refused_second_swing_keeps_the_first_lengths() -> None:
    from threedarm_gui.core.swing_calibration import calibrate_swing

    cfg = SimConfig(
        movement=MovementSpec(kind="swing", free_after=True), duration_s=80.0, seed=312,
        realism=Realism(("imu",)),
    )  # fmt: skip
    streams, _ = accel_corrected_streams(simulate(cfg).streams, set())
    c = calibrate_swing(streams, side=cfg.side).calibration
    assert c is not None
    base = TrackerConfig(side=cfg.side, calibration=c, upper_length_m=c.upper_length_m,
                         lower_length_m=c.lower_length_m)  # fmt: skip
    setup = tracking_setup(streams, base, swing_again=lambda turned: "no swing found")
    assert setup.swing_lengths == {
        "applied": False, "reason": "no swing found",
        "upper_length_m": c.upper_length_m, "lower_length_m": c.lower_length_m,
    }  # fmt: skip
    assert setup.config.calibration is not None
    assert setup.config.calibration.upper_length_m == c.upper_length_m
