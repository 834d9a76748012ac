"""Sensor error model: each term has the configured size and switches off."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt
from threedarm_gui.sim import (
    ArmSimulator,
    MagneticDisturbance,
    Mounting,
    MovementSpec,
    SensorModel,
    SimConfig,
    simulate,
)

IDEAL = SensorModel.ideal()


def still(model: SensorModel, duration: float = 60.0, seed: int = 4, **kw: object) -> SimConfig:
    return SimConfig(
        movement=MovementSpec(kind="still", still_s=duration, sway_deg=0.0),
        sensors=model,
        seed=seed,
        mounting=Mounting.aligned(),
        **kw,  # type: ignore[arg-type]
    )


def test_white_noise_levels_follow_the_densities() -> None:
    m = dataclasses.replace(
        IDEAL, gyro_noise_dps_rthz=0.01, accel_noise_ug_rthz=300.0, mag_noise_ut=0.3
    )
    s = simulate(still(m), with_truth=False).streams["upper"]
    rate = 100.0
    np.testing.assert_allclose(np.std(s.gyr, axis=0), math.radians(0.01) * 10.0, rtol=0.05)
    acc_sigma = 300e-6 * 9.80665 * math.sqrt(rate)
    np.testing.assert_allclose(np.std(s.acc, axis=0), acc_sigma, rtol=0.05)
    np.testing.assert_allclose(np.std(s.mag, axis=0), 0.3, rtol=0.05)
    np.testing.assert_allclose(np.mean(s.acc, axis=0), [0, 0, 9.81], atol=5 * acc_sigma / 77)


def test_biases_and_hard_iron_are_constant_and_bounded() -> None:
    m = dataclasses.replace(IDEAL, gyro_bias_dps=1.0, accel_bias_ms2=0.05, mag_hard_iron_ut=5.0)
    res = simulate(still(m, duration=5.0), with_truth=False)
    ideal = simulate(still(IDEAL, duration=5.0), with_truth=False)
    biases = []
    for name, s in res.streams.items():
        g = s.gyr - ideal.streams[name].gyr
        assert np.ptp(g, axis=0) == pytest.approx([0, 0, 0], abs=1e-12)
        assert np.all(np.abs(g[0]) <= math.radians(1.0))
        assert np.all(np.abs(s.acc[0] - ideal.streams[name].acc[0]) <= 0.05)
        assert np.all(np.abs(s.mag[0] - ideal.streams[name].mag[0]) <= 5.0)
        biases.append(g[0])
    assert np.max(np.abs(biases[0] - biases[1])) > 1e-4  # each sensor its own
    assert np.max(np.abs(biases[0])) > math.radians(0.1)


def test_gyro_bias_random_walk_has_the_configured_step() -> None:
    walk = 0.01  # °/s/√s
    m = dataclasses.replace(IDEAL, gyro_bias_walk_dps_rts=walk)
    s = simulate(still(m, duration=200.0), with_truth=False).streams["lower"]
    steps = np.diff(s.gyr, axis=0)
    np.testing.assert_allclose(np.std(steps, axis=0), math.radians(walk) * 0.1, rtol=0.05)


def test_saturation_clips_at_the_ranges() -> None:
    cfg = SimConfig(
        movement=MovementSpec(kind="free", still_s=1.0),
        sensors=dataclasses.replace(IDEAL, gyro_range_dps=50.0, accel_range_g=1.2),
        duration_s=30.0,
    )
    s = simulate(cfg, with_truth=False).streams["lower"]
    lim = math.radians(50.0)
    assert np.max(np.abs(s.gyr)) == pytest.approx(lim)
    assert np.max(np.abs(s.acc)) == pytest.approx(1.2 * 9.80665)
    assert np.mean(np.abs(s.gyr) >= lim) > 0.01


def test_packet_loss_and_bursts() -> None:
    m = dataclasses.replace(IDEAL, packet_loss=0.1)
    s = simulate(still(m, duration=100.0), with_truth=False).streams["upper"]
    seq = s.extra["seq"]
    assert 1.0 - len(s) / 10001 == pytest.approx(0.1, abs=0.01)
    assert np.all(np.diff(seq) >= 1)
    b = dataclasses.replace(IDEAL, burst_rate_hz=0.2, burst_mean_s=0.5)
    sb = simulate(still(b, duration=300.0), with_truth=False).streams["upper"]
    gaps = np.diff(sb.extra["seq"]) - 1
    gaps = gaps[gaps > 0]
    assert 30 <= len(gaps) <= 90  # ≈ 60 bursts in 300 s
    assert np.mean(gaps) == pytest.approx(50.0, rel=0.35)  # 0.5 s at 100 Hz


def test_clocks_have_own_rate_phase_and_bounded_jitter() -> None:
    m = dataclasses.replace(IDEAL, clock_ppm=50.0, random_phase=True, jitter_s=0.0005)
    res = simulate(still(m, duration=100.0), with_truth=False)
    u, lo = res.streams["upper"], res.streams["lower"]
    for s in (u, lo):
        assert np.all(np.diff(s.t) > 0)
        k = s.extra["seq"]
        slope, icpt = np.polyfit(k, s.t, 1)
        assert abs(slope * 100.0 - 1.0) < 60e-6  # within ±50 ppm (+ fit noise)
        assert 0.0 <= icpt < 0.0101
        resid = s.t - (slope * k + icpt)
        assert np.std(resid) == pytest.approx(0.0005, rel=0.1)
        assert np.max(np.abs(resid)) < 0.0046
    assert u.t[0] != lo.t[0]
    exact = simulate(still(IDEAL, duration=2.0), with_truth=False).streams["upper"]
    np.testing.assert_array_equal(exact.t, np.arange(201) / 100.0)


def test_magnetic_disturbance_only_inside_its_interval() -> None:
    dist = (
        MagneticDisturbance("upper", 10.0, 20.0, (30.0, 0.0, 0.0), frame="earth"),
        MagneticDisturbance("lower", 30.0, 35.0, (0.0, 0.0, 15.0), frame="sensor"),
    )
    m = dataclasses.replace(IDEAL, disturbances=dist)
    cfg = SimConfig(
        movement=MovementSpec(kind="free", still_s=5.0),
        sensors=m,
        duration_s=40.0,
        mounting=Mounting.random(1),
        heading_deg=20.0,
    )
    clean = simulate(dataclasses.replace(cfg, sensors=IDEAL), with_truth=False)
    res = simulate(cfg, with_truth=False)
    du = res.streams["upper"].mag - clean.streams["upper"].mag
    dl = res.streams["lower"].mag - clean.streams["lower"].mag
    tu = res.streams["upper"].t
    tl = res.streams["lower"].t
    assert np.all(du[(tu < 10.0) | (tu > 20.0)] == 0.0)
    assert np.all(dl[(tl < 30.0) | (tl > 35.0)] == 0.0)
    inside = (tu > 10.5) & (tu < 19.5)
    q_enu = ArmSimulator(cfg).truth_at(tu[inside]).q_upper_sensor_enu
    assert q_enu is not None
    expect = qt.rotate(qt.conjugate(q_enu), np.array([30.0, 0.0, 0.0]))
    np.testing.assert_allclose(du[inside], expect, atol=1e-9)
    sel = (tl > 30.5) & (tl < 34.5)
    np.testing.assert_allclose(dl[sel], np.tile([0.0, 0.0, 15.0], (int(sel.sum()), 1)), atol=1e-9)
    assert np.max(np.abs(du[(tu > 10.0) & (tu < 10.5)])) < 30.0  # it fades in


def test_default_model_is_noisy_and_ideal_is_exact() -> None:
    noisy = simulate(still(SensorModel(), duration=10.0), with_truth=False).streams["upper"]
    exact = simulate(still(IDEAL, duration=10.0), with_truth=False).streams["upper"]
    assert np.std(noisy.gyr[:, 0]) > 0
    np.testing.assert_allclose(exact.gyr, 0.0, atol=1e-15)
    np.testing.assert_allclose(exact.acc, [[0, 0, 9.81]] * len(exact), atol=1e-12)


def test_switching_one_term_off_leaves_the_others_unchanged() -> None:
    full = dataclasses.replace(IDEAL, gyro_noise_dps_rthz=0.01, mag_noise_ut=0.3)
    part = dataclasses.replace(full, gyro_noise_dps_rthz=0.0)
    a = simulate(still(full, duration=5.0), with_truth=False).streams["upper"]
    b = simulate(still(part, duration=5.0), with_truth=False).streams["upper"]
    np.testing.assert_array_equal(a.mag, b.mag)
    assert not np.array_equal(a.gyr, b.gyr)
