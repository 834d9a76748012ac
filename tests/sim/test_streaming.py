"""Incremental simulation equals the batch one; results are deterministic."""

from __future__ import annotations

import dataclasses

import numpy as np

from threedarm_gui.sim import ArmSimulator, Mounting, MovementSpec, SensorModel, SimConfig, simulate
from threedarm_gui.sim.sensor_model import BLOCK

NOISY = dataclasses.replace(SensorModel(), packet_loss=0.05, burst_rate_hz=0.5, burst_mean_s=0.3)


def cfg(**kw: object) -> SimConfig:
    base: dict[str, object] = {
        "movement": MovementSpec(kind="swing", free_after=True),
        "sensors": NOISY,
        "mounting": Mounting.random(8),
        "seed": 21,
        "duration_s": 200.0,
    }
    base.update(kw)
    return SimConfig(**base)  # type: ignore[arg-type]


def test_incremental_equals_batch_for_any_chunking() -> None:
    c = cfg()
    batch = simulate(c, with_truth=False)
    assert len(batch.streams["upper"]) > 1.5 * BLOCK  # crosses block boundaries
    rng = np.random.default_rng(0)
    sim = ArmSimulator(c)
    t, got = 0.0, []
    while t < 200.0:
        t = min(200.0, t + float(rng.choice([0.003, 0.02, 0.5, 7.0, 41.0])))
        got += sim.advance(t)
    assert got == sorted(got, key=lambda s: s.t)
    for name in ("upper", "lower"):
        mine = [s for s in got if s.sensor == name]
        b = batch.streams[name]
        assert len(mine) == len(b)
        np.testing.assert_array_equal([s.t for s in mine], b.t)
        np.testing.assert_array_equal([s.acc for s in mine], b.acc)
        np.testing.assert_array_equal([s.gyr for s in mine], b.gyr)
        np.testing.assert_array_equal([s.mag for s in mine], b.mag)
        np.testing.assert_array_equal([s.extra["seq"] for s in mine], b.extra["seq"])


def test_advance_never_repeats_and_goes_on_past_the_duration() -> None:
    sim = ArmSimulator(cfg(duration_s=5.0))
    first = sim.advance(1.0)
    assert sim.advance(1.0) == []
    later = sim.advance(600.0)  # ten minutes of free movement after the swing
    assert first[-1].t <= 1.0 < later[0].t
    assert later[-1].t > 599.0
    wrist = sim.truth_at(np.array([300.0, 550.0])).wrist
    assert np.linalg.norm(wrist[0] - wrist[1]) > 1e-3  # still moving


def test_same_seed_same_samples_other_seed_other_noise() -> None:
    a = simulate(cfg(duration_s=30.0))
    b = simulate(cfg(duration_s=30.0))
    c = simulate(cfg(duration_s=30.0, seed=22))
    for name in ("upper", "lower"):
        assert a.streams[name].acc.tobytes() == b.streams[name].acc.tobytes()
        assert a.streams[name].t.tobytes() == b.streams[name].t.tobytes()
        assert not np.array_equal(a.streams[name].gyr[:100], c.streams[name].gyr[:100])
    assert a.truth is not None and b.truth is not None
    assert a.truth.wrist.tobytes() == b.truth.wrist.tobytes()


def test_truth_interpolation_matches_exact_truth_between_grid_points() -> None:
    c = cfg(duration_s=60.0, sensors=SensorModel.ideal())
    res = simulate(c)
    assert res.truth is not None
    t = np.linspace(0.0, 60.0, 777)
    interp = res.truth.at(t)
    exact = ArmSimulator(c).truth_at(t)
    assert np.max(np.abs(interp.wrist - exact.wrist)) < 2e-3  # 100 Hz grid, linear
    from threedarm_gui.core import quaternion as qt

    assert np.max(qt.angle_between(interp.q_lower_sensor_gb, exact.q_lower_sensor_gb)) < 2e-3
    assert list(interp.phase[:5]) == ["still"] * 5
    at_grid = res.truth.at(res.truth.t[:50])
    np.testing.assert_array_equal(at_grid.wrist, res.truth.wrist[:50])


def test_an_hour_at_50_hz_is_fast_and_complete() -> None:
    import time

    c = SimConfig(
        movement=MovementSpec(kind="free"), rate_hz=50.0, duration_s=3600.0, truth_rate_hz=1.0
    )
    t0 = time.perf_counter()
    res = simulate(c)
    elapsed = time.perf_counter() - t0
    # ≈ 1.5 s here; the bound leaves room for a loaded machine (8 h must stay < 1 min).
    assert elapsed < 7.0
    for s in res.streams.values():
        assert abs(len(s) - 180_000) < 5
    assert res.truth is not None and len(res.truth) == 3601
