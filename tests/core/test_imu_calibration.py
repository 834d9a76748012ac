"""Sensor-error calibration from still poses (``core.imu_calibration``): recovers the
simulator's datasheet errors (drawn by ``sim.realistic``, code the fit does not share),
refuses recordings that cannot pin them down, and round-trips through JSON."""

from __future__ import annotations

import math

import numpy as np
import pytest

from threedarm_gui.core.imu_calibration import (
    ImuCalibration,
    ImuCalibrationError,
    calibrate_imu,
    still_intervals,
)
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.sim.realistic import draw_placement

REAL = Realism(("imu",))


@pytest.fixture(scope="module")
def poses():
    return simulate(SimConfig(movement=MovementSpec(kind="imu_poses"), seed=4, realism=REAL))


def _non_rotation(m: np.ndarray) -> tuple[float, float]:
    """Largest entry of ``m`` minus its nearest rotation, and that rotation's angle (deg)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    return float(np.abs(m - r).max()), math.degrees(math.acos((np.trace(r) - 1.0) / 2.0))


@pytest.mark.parametrize("index,sensor", [(0, "upper"), (1, "lower")])
def test_the_datasheet_errors_are_recovered(poses, index: int, sensor: str) -> None:
    cal = calibrate_imu(poses.streams[sensor])
    placement = draw_placement(REAL, 4, index, 0.3, "right", None)
    before_acc, _ = _non_rotation(placement.accel_t)
    before_gyr, _ = _non_rotation(placement.gyro_t)
    assert before_acc > 0.005 and before_gyr > 0.005  # the seed has errors worth fitting
    # Corrected ∘ true error = a rotation (the axes' unobservable turn), nothing else.
    acc_left, acc_turn = _non_rotation(cal.acc_matrix @ placement.accel_t)
    gyr_left, gyr_turn = _non_rotation(cal.gyro_matrix @ placement.gyro_t)
    assert acc_left < 0.1 * before_acc, (acc_left, before_acc)
    assert gyr_left < 0.3 * before_gyr, (gyr_left, before_gyr)
    # The gyro is calibrated into the corrected accelerometer's axes: the same small turn.
    assert acc_turn < 2.0 and abs(acc_turn - gyr_turn) < 0.3, (acc_turn, gyr_turn)
    assert cal.poses >= 16 and cal.acc_rms_m_s2 < 0.01 and cal.gyro_rms_deg < 0.7


def test_the_accelerometer_offset_is_recovered(poses) -> None:
    from threedarm_gui.sim.sensor_model import draw_constants  # the simulator's own draw

    cal = calibrate_imu(poses.streams["upper"])
    cfg = poses.config
    true_b = draw_constants(cfg.effective_sensors, cfg.rate_hz, 4, 0).accel_bias
    assert np.abs(true_b).max() > 0.1
    np.testing.assert_allclose(cal.acc_bias_m_s2, true_b, atol=0.03)


def test_too_few_poses_are_refused() -> None:
    res = simulate(SimConfig(movement=MovementSpec(kind="test1"), seed=1, realism=REAL))
    with pytest.raises(ImuCalibrationError, match="still poses found"):
        calibrate_imu(res.streams["upper"])


def test_still_intervals_ignore_the_gyro_offset() -> None:
    t = np.arange(0.0, 6.0, 0.01)
    gyr = np.tile(np.radians([9.0, -7.0, 5.0]), (t.size, 1))  # a large offset, no motion
    gyr[(t > 2.0) & (t < 3.0)] += np.radians([0.0, 90.0, 0.0])  # one turn
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    iv = still_intervals(t, acc, gyr)
    assert len(iv) == 2 and t[iv[0].i1 - 1] < 2.0 and t[iv[1].i0] > 3.0


def test_json_round_trip_and_bad_files(poses) -> None:
    cal = calibrate_imu(poses.streams["lower"])
    back = ImuCalibration.from_json(cal.to_json())
    np.testing.assert_allclose(back.acc_matrix, cal.acc_matrix, atol=1e-8)
    np.testing.assert_allclose(back.gyro_matrix, cal.gyro_matrix, atol=1e-8)
    bad = cal.to_json() | {"gyro_matrix": [[2.0, 0, 0], [0, 1, 0], [0, 0, 1]]}
    with pytest.raises(ValueError, match="gyro_matrix is more than 20 %"):
        ImuCalibration.from_json(bad)
    with pytest.raises(ValueError, match="missing or malformed"):
        ImuCalibration.from_json({"acc_matrix": [[1, 0, 0]]})


def test_apply_corrects_the_readings(poses) -> None:
    s = poses.streams["upper"]
    cal = calibrate_imu(s)
    out = cal.apply(s)
    assert isinstance(out, SensorStream) and out.acc.shape == s.acc.shape
    i = 100
    a, g = cal.apply_row(s.acc[i], s.gyr[i])
    np.testing.assert_allclose(out.acc[i], a)
    np.testing.assert_allclose(out.gyr[i], g)
    np.testing.assert_array_equal(out.mag, s.mag)
