"""The simulated IMU readings are physical: checked against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt
from threedarm_gui.sim import ArmSimulator, Mounting, MovementSpec, SensorModel, SimConfig
from threedarm_gui.sim import simulate as run_sim

SENSORS = ("upper", "lower")


def ideal_cfg(kind: str = "free", **kw: object) -> SimConfig:
    args: dict[str, object] = {
        "movement": MovementSpec(kind=kind, still_s=1.0, sway_deg=0.0),
        "sensors": SensorModel.ideal(),
        "mounting": Mounting.random(3),
        "seed": 11,
        "heading_deg": 37.0,
    }
    args.update(kw)
    return SimConfig(**args)  # type: ignore[arg-type]


def integrate_body_rate(q0: np.ndarray, gyr: np.ndarray, dt: float, body: bool) -> np.ndarray:
    """Integrate dq/dt = ½ q ⊗ ω (body) or ½ ω ⊗ q (a wrong, world-frame reading)."""
    q = q0.copy()
    for k in range(len(gyr) - 1):
        w0, w1 = gyr[k], gyr[k + 1]
        # Fourth-order commutator-free step for a linearly varying rate.
        rv = 0.5 * (w0 + w1) * dt + (dt * dt / 12.0) * np.cross(w0, w1)
        dq = qt.from_rotvec(rv)
        q = qt.multiply(q, dq) if body else qt.multiply(dq, q)
    return q


@pytest.mark.parametrize("sensor", SENSORS)
def test_integrated_gyro_reproduces_true_orientation(sensor: str) -> None:
    cfg = ideal_cfg(rate_hz=1000.0, duration_s=7.0)
    res = run_sim(cfg)
    s = res.streams[sensor]
    sim = ArmSimulator(cfg)
    truth = sim.truth_at(s.t)
    q_true = truth.sensor_gb(sensor)
    assert np.ptp(np.linalg.norm(s.gyr, axis=1)) > 1.0  # it really moved
    q_end = integrate_body_rate(q_true[0], s.gyr, 1e-3, body=True)
    assert float(qt.angle_between(q_end, q_true[-1])) < 1e-4
    # The check can fail: the same rates read as world-frame rates end far off.
    q_wrong = integrate_body_rate(q_true[0], s.gyr, 1e-3, body=False)
    assert float(qt.angle_between(q_wrong, q_true[-1])) > 0.05


@pytest.mark.parametrize("sensor", SENSORS)
def test_gyro_equals_differentiated_orientation(sensor: str) -> None:
    cfg = ideal_cfg(duration_s=20.0)
    sim = ArmSimulator(cfg)
    t = np.linspace(2.0, 19.0, 400)
    h = 1e-5
    qa = sim.truth_at(t - h).sensor_gb(sensor)
    qb = sim.truth_at(t + h).sensor_gb(sensor)
    q = sim.truth_at(t).sensor_gb(sensor)
    dq = (qb - qa) / (2 * h)
    omega_fd = 2.0 * qt.multiply(qt.conjugate(q), dq)[:, 1:]
    ideal = sim.ideal(sensor, t)
    assert np.max(np.abs(ideal.gyr - omega_fd)) < 1e-5
    assert np.max(np.abs(ideal.gyr)) > 0.5


@pytest.mark.parametrize("sensor", SENSORS)
def test_accelerometer_equals_differentiated_position(sensor: str) -> None:
    cfg = ideal_cfg(duration_s=20.0)
    sim = ArmSimulator(cfg)
    t = np.linspace(2.0, 19.0, 400)
    h = 1e-3

    def pos(tt: np.ndarray) -> np.ndarray:
        tr = sim.truth_at(tt)
        return tr.elbow if sensor == "upper" else tr.wrist

    p_dd = (pos(t + h) - 2 * pos(t) + pos(t - h)) / h**2
    q = sim.truth_at(t).sensor_gb(sensor)
    expected = qt.rotate(qt.conjugate(q), p_dd - np.array([0.0, 0.0, -9.81]))
    acc = sim.ideal(sensor, t).acc
    assert np.max(np.abs(acc - expected)) < 2e-3
    # Motion adds more than noise-level dynamic acceleration on top of gravity.
    assert np.max(np.abs(np.linalg.norm(acc, axis=1) - 9.81)) > 1.0


@pytest.mark.parametrize("sensor", SENSORS)
def test_accelerometer_at_rest_is_rotated_gravity(sensor: str) -> None:
    cfg = ideal_cfg("still", duration_s=5.0)
    res = run_sim(cfg)
    s = res.streams[sensor]
    q = ArmSimulator(cfg).truth_at(s.t).sensor_gb(sensor)
    expected = qt.rotate(qt.conjugate(q), np.array([0.0, 0.0, 9.81]))
    np.testing.assert_allclose(s.acc, expected, atol=1e-12)
    np.testing.assert_allclose(s.gyr, 0.0, atol=1e-12)
    aligned = run_sim(ideal_cfg("still", duration_s=1.0, mounting=Mounting.aligned()))
    acc = aligned.streams[sensor].acc
    assert len(acc) == 101  # 0 ≤ t ≤ 1 s at 100 Hz
    np.testing.assert_allclose(acc, [[0.0, 0.0, 9.81]] * len(acc), atol=1e-12)


@pytest.mark.parametrize("sensor", SENSORS)
def test_magnetometer_is_rotated_earth_field(sensor: str) -> None:
    cfg = ideal_cfg(duration_s=15.0)
    res = run_sim(cfg)
    s = res.streams[sensor]
    tr = ArmSimulator(cfg).truth_at(s.t)
    q_enu = tr.q_upper_sensor_enu if sensor == "upper" else tr.q_lower_sensor_enu
    assert q_enu is not None
    expected = qt.rotate(qt.conjugate(q_enu), np.array([0.0, 20.0, -44.0]))
    np.testing.assert_allclose(s.mag, expected, atol=1e-10)


def test_heading_facing_north_puts_gb_x_to_the_south() -> None:
    cfg = ideal_cfg("still", duration_s=1.0, mounting=Mounting.aligned(), heading_deg=0.0)
    mag = run_sim(cfg).streams["upper"].mag
    np.testing.assert_allclose(mag, [[-20.0, 0.0, -44.0]] * len(mag), atol=1e-10)
    east = ideal_cfg("still", duration_s=1.0, mounting=Mounting.aligned(), heading_deg=90.0)
    # Facing east: GB x points west, GB y (right hand) south.
    np.testing.assert_allclose(
        run_sim(east).streams["upper"].mag[0], [0.0, -20.0, -44.0], atol=1e-10
    )


def test_left_arm_is_the_mirror_image_of_the_right() -> None:
    right = ideal_cfg(duration_s=15.0, mounting=Mounting.aligned())
    left = ideal_cfg(duration_s=15.0, mounting=Mounting.aligned(), side="left")
    rr, ll = run_sim(right), run_sim(left)
    assert rr.truth is not None and ll.truth is not None
    m = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(ll.truth.elbow, rr.truth.elbow * m, atol=1e-12)
    np.testing.assert_allclose(ll.truth.wrist, rr.truth.wrist * m, atol=1e-12)
    np.testing.assert_allclose(
        ll.truth.q_lower_gb, rr.truth.q_lower_gb * [1, -1, 1, -1], atol=1e-12
    )
    for s in SENSORS:
        np.testing.assert_allclose(ll.streams[s].gyr, rr.streams[s].gyr * [-1, 1, -1], atol=1e-12)
        np.testing.assert_allclose(ll.streams[s].acc, rr.streams[s].acc * m, atol=1e-12)
    assert np.max(rr.truth.wrist[:, 1]) > 0.1  # the right arm did go to its right
    np.testing.assert_allclose(ll.truth.shoulder_deg, rr.truth.shoulder_deg, atol=1e-9)


def test_abduction_goes_to_the_subjects_side() -> None:
    r = run_sim(ideal_cfg("test1", mounting=Mounting.aligned()))
    lft = run_sim(ideal_cfg("test1", mounting=Mounting.aligned(), side="left"))
    assert r.truth is not None and lft.truth is not None
    assert r.truth.wrist[:, 1].max() == pytest.approx(0.65, abs=1e-3)  # +y: subject's right
    assert lft.truth.wrist[:, 1].min() == pytest.approx(-0.65, abs=1e-3)


def test_segment_geometry_and_elbow_invariant() -> None:
    cfg = ideal_cfg("flexpron", duration_s=20.0, upper_length_m=0.28, lower_length_m=0.31)
    res = run_sim(cfg)
    tr = res.truth
    assert tr is not None
    np.testing.assert_allclose(
        tr.elbow, qt.rotate(tr.q_upper_gb, np.array([0.0, 0.0, -0.28])), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.norm(tr.wrist - tr.elbow, axis=1), 0.31, atol=1e-12)
    y_u = qt.rotate(tr.q_upper_gb, np.array([0.0, 1.0, 0.0]))
    z_l = qt.rotate(tr.q_lower_gb, np.array([0.0, 0.0, 1.0]))
    y_l = qt.rotate(tr.q_lower_gb, np.array([0.0, 1.0, 0.0]))
    z_u = qt.rotate(tr.q_upper_gb, np.array([0.0, 0.0, 1.0]))
    # The 2-DoF elbow keeps Y_U ⟂ Z_L (errata); the thesis's Y_L · Z_U is not zero.
    assert np.max(np.abs(np.sum(y_u * z_l, axis=1))) < 1e-12
    assert np.max(np.abs(np.sum(y_l * z_u, axis=1))) > 0.3
    rel = qt.multiply(qt.conjugate(tr.q_upper_gb), tr.q_lower_gb)
    expect = qt.multiply(
        qt.from_axis_angle([0, 1, 0], np.radians(tr.elbow_flexion_deg)),
        qt.from_axis_angle([0, 0, 1], np.radians(tr.pronation_deg)),
    )
    assert np.max(qt.angle_between(rel, expect)) < 1e-9


@pytest.mark.parametrize("sensor", SENSORS)
def test_a_moving_shoulder_adds_its_acceleration_and_nothing_else(sensor: str) -> None:
    cfg = ideal_cfg(duration_s=20.0, shoulder_rms_m=0.03)
    sim = ArmSimulator(cfg)
    fixed = ArmSimulator(ideal_cfg(duration_s=20.0))
    t = np.linspace(2.0, 19.0, 400)
    h = 1e-3

    def pos(tt: np.ndarray) -> np.ndarray:  # absolute: the shoulder plus the arm
        tr = sim.truth_at(tt)
        return sim.shoulder_position(tt) + (tr.elbow if sensor == "upper" else tr.wrist)

    p_dd = (pos(t + h) - 2 * pos(t) + pos(t - h)) / h**2
    q = sim.truth_at(t).sensor_gb(sensor)
    expected = qt.rotate(qt.conjugate(q), p_dd - np.array([0.0, 0.0, -9.81]))
    moving, still = sim.ideal(sensor, t), fixed.ideal(sensor, t)
    assert np.max(np.abs(moving.acc - expected)) < 2e-3
    # The shoulder really moves (about 3 cm rms per axis) and the sensors feel it …
    s = sim.shoulder_position(np.linspace(0.0, 60.0, 6001))
    assert 0.02 < float(np.sqrt(np.mean(s**2))) < 0.04
    assert np.max(np.abs(moving.acc - still.acc)) > 0.1
    # … while orientations, rates, field and the shoulder-relative truth stay the same.
    np.testing.assert_allclose(moving.gyr, still.gyr, atol=1e-12)
    np.testing.assert_allclose(moving.mag, still.mag, atol=1e-12)
    np.testing.assert_allclose(sim.truth_at(t).wrist, fixed.truth_at(t).wrist, atol=1e-12)
    np.testing.assert_allclose(fixed.shoulder_position(t), 0.0)


def test_the_shoulder_fades_in_after_the_still_pose_smoothly() -> None:
    cfg = ideal_cfg(duration_s=20.0, shoulder_rms_m=0.03)  # still pose of 1 s
    sim = ArmSimulator(cfg)
    assert sim.shoulder is not None
    t = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(sim.shoulder_position(t), 0.0, atol=1e-15)
    # Across the ramp the exact acceleration is the position's second difference.
    tt = np.linspace(0.5, 4.0, 300)
    h = 1e-3
    p = sim.shoulder_position
    p_dd = (p(tt + h) - 2 * p(tt) + p(tt - h)) / h**2
    np.testing.assert_allclose(sim.shoulder.acceleration(tt), p_dd, atol=1e-5)
