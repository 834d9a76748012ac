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
