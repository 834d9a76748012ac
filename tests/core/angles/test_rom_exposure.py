"""ROM, repetitions, tasks and exposure: known answers on simulated and synthetic series."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from threedarm_gui.core.exposure import exposure, exposure_per_hour, rula_lower_arm, rula_upper_arm
from threedarm_gui.core.joint_angles import joint_angles
from threedarm_gui.core.live_results import LiveResults
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.range_of_motion import (
    Task,
    normative_comparison,
    repetitions,
    summarise,
    tasks_from_meta,
    with_task,
)
from threedarm_gui.sim import SensorModel, SimConfig
from threedarm_gui.sim.repetitions import RepetitionSimulator

BLOCKS = {
    "right": [
        ("flexion", "shoulder_flexion", 5),
        ("abduction", "shoulder_abduction", 13),
        ("elbow", "elbow_flexion", 30),
    ],
    "left": [("flexion", "shoulder_flexion", 21), ("elbow", "elbow_flexion", 8)],
}
ANGLE = {"flexion": "shoulder_flexion", "abduction": "shoulder_abduction", "elbow": "elbow_flexion"}


@pytest.mark.parametrize("side", ["right", "left"])
def test_repetition_counts_and_peaks_on_simulated_tasks(side: str) -> None:
    sim = RepetitionSimulator(SimConfig(seed=3, side=side, sensors=SensorModel()), BLOCKS[side])
    streams = sim.advance_streams(sim.duration_s)
    res = process_session(streams, TrackerConfig(side=side))
    a = joint_angles(res.q_upper, res.q_lower, side).as_dict()
    for (label, _, n), (lab, t0, t1) in zip(BLOCKS[side], sim.tasks, strict=True):
        assert label == lab
        m = (res.t >= t0) & (res.t <= t1)
        s = summarise(label, res.t, a, m)
        reps = s.repetitions[ANGLE[label]]
        assert reps.count == n, f"{side} {label}: {reps.count} reps, expected {n}"
        true = np.array(sim.peaks_deg[label])
        assert np.abs(reps.peak_deg - true).max() < 3.0
        assert s.rom[ANGLE[label]].max == pytest.approx(true.max(), abs=3.0)
        # Each rep is out (0.8-1.6 s) + hold (0.1-0.5 s) + back (0.8-1.6 s).
        assert np.all((reps.duration_s > 1.0) & (reps.duration_s < 3.8))


def test_repetitions_ignore_wiggles_below_the_prominence() -> None:
    t = np.arange(0.0, 60.0, 0.01)
    x = 50.0 + 40.0 * np.sin(2 * np.pi * 0.2 * t) + 5.0 * np.sin(2 * np.pi * 3.0 * t)
    assert repetitions(t, x, prominence_deg=20.0).count == 12
    assert repetitions(t, 5.0 * np.sin(2 * np.pi * 1.0 * t), prominence_deg=20.0).count == 0


def test_tasks_from_sidecar_and_their_errors() -> None:
    meta = {"tasks": [{"label": "comb hair", "t_start_s": 12.0, "t_end_s": 30.5}]}
    (task,) = tasks_from_meta(meta)
    assert (task.label, task.t_start_s, task.t_end_s) == ("comb hair", 12.0, 30.5)
    assert tasks_from_meta({}) == []
    with pytest.raises(ValueError, match=r"s\.json: tasks\[0\] needs"):
        tasks_from_meta({"tasks": [{"label": "x"}]}, "s.json")
    with pytest.raises(ValueError, match="ends before it starts"):
        tasks_from_meta({"tasks": [{"label": "x", "t_start_s": 5, "t_end_s": 2}]})
    added = with_task(meta | {"side": "left"}, Task("reach", 2.0, 8.0))
    assert [t.label for t in tasks_from_meta(added)] == ["reach", "comb hair"]
    assert added["side"] == "left" and len(meta["tasks"]) == 1  # the input is not changed


def test_normative_comparison_uses_the_direction_of_each_movement() -> None:
    t = np.linspace(0.0, 10.0, 101)
    s = summarise("all", t, {"shoulder_flexion": np.linspace(-40.0, 150.0, 101)})
    rows = {m: (v, n) for m, v, n in normative_comparison(s.rom)}
    assert rows["shoulder flexion"] == (pytest.approx(150.0), 180.0)
    assert rows["shoulder extension"] == (pytest.approx(40.0), 60.0)
    assert "elbow flexion" not in rows


def _banded_session() -> tuple[np.ndarray, np.ndarray]:
    """100 Hz, 100 s: 40 s at 10°, 25 s at 35°, 20 s at 50°, 10 s at 75°, 5 s at 100°."""
    t = np.arange(0.0, 100.0, 0.01)
    bands = [(40.0, 10.0), (25.0, 35.0), (20.0, 50.0), (10.0, 75.0), (5.0, 100.0)]
    inc = np.concatenate([np.full(round(d * 100), v) for d, v in bands])
    return t, inc


def test_exposure_on_known_time_in_each_band() -> None:
    t, inc = _banded_session()
    zeros = np.zeros_like(t)
    e = exposure(t, inc, inc, zeros, np.full_like(t, 80.0))
    assert e.tracked_s == pytest.approx(100.0)
    expected_above = {20: 60.0, 30: 60.0, 45: 35.0, 60: 15.0, 90: 5.0}
    for th, pct in expected_above.items():
        assert e.above_pct[th] == pytest.approx(pct, abs=0.02)
    assert e.percentiles_deg == {10: 10.0, 50: 35.0, 90: 75.0, 99: 100.0}
    assert e.mean_deg == pytest.approx(0.4 * 10 + 0.25 * 35 + 0.2 * 50 + 0.1 * 75 + 0.05 * 100)
    assert e.max_deg == 100.0
    assert e.zone_pct["acceptable"] == pytest.approx(40.0, abs=0.02)
    assert e.zone_pct["conditional"] == pytest.approx(45.0, abs=0.02)
    assert e.zone_pct["not acceptable"] == pytest.approx(15.0, abs=0.02)
    # RULA upper arm: 1 (10°), 2 (35°), 3 (50°, 75°), 4 (100°); lower arm all 1 (80°).
    assert e.rula_upper_pct[1] == pytest.approx(40.0, abs=0.02)
    assert e.rula_upper_pct[2] == pytest.approx(25.0, abs=0.02)
    assert e.rula_upper_pct[3] == pytest.approx(30.0, abs=0.02)
    assert e.rula_upper_pct[4] == pytest.approx(5.0, abs=0.02)
    assert e.rula_lower_pct[1] == pytest.approx(100.0)
    # A 10 s gap counts for at most 0.1 s, not as time in the band before it.
    gap = t >= 50.0
    e2 = exposure(np.where(gap, t + 10.0, t), inc, inc, zeros, zeros)
    assert e2.tracked_s == pytest.approx(100.0, abs=0.2)


def test_rula_scores() -> None:
    inc = np.array([10.0, 30.0, 30.0, 60.0, 120.0, 30.0])
    flex = np.array([10.0, 30.0, -30.0, 60.0, 120.0, 0.0])
    abd = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 30.0])
    assert rula_upper_arm(inc, flex, abd).tolist() == [1, 2, 2, 3, 4, 3]
    assert rula_lower_arm(np.array([30.0, 60.0, 90.0, 100.0, 130.0])).tolist() == [2, 1, 1, 1, 2]


def test_eight_hour_summary_in_seconds() -> None:
    t = np.arange(0.0, 8 * 3600.0, 0.01)
    rng = np.random.default_rng(0)
    inc = 45.0 + 40.0 * np.sin(2 * np.pi * t / 7.0) + rng.normal(0.0, 0.5, t.size)
    start = time.perf_counter()
    e = exposure(t, inc, inc, np.zeros_like(t), inc)
    hours = exposure_per_hour(t, inc, inc, np.zeros_like(t), inc)
    elapsed = time.perf_counter() - start
    assert len(hours) == 8
    assert e.movement_freq_per_min == pytest.approx(60.0 / 7.0, rel=0.01)
    assert elapsed < 15.0, f"{elapsed:.1f} s"


def test_en1005_middle_zone_verdict_follows_the_stated_frequency_limit() -> None:
    from threedarm_gui.core.exposure import EN1005_FREQ_LIMIT_PER_MIN

    t = np.arange(0.0, 300.0, 0.02)
    verdicts = {}
    for per_min in (0.5 * EN1005_FREQ_LIMIT_PER_MIN, 1.5 * EN1005_FREQ_LIMIT_PER_MIN):
        inc = 40.0 + 30.0 * np.sin(2 * np.pi * t * per_min / 60.0)
        e = exposure(t, inc, inc, np.zeros_like(t), inc)
        assert e.movement_freq_per_min == pytest.approx(per_min, rel=0.02)
        doc = e.to_json()
        assert doc["en1005_freq_limit_per_min"] == EN1005_FREQ_LIMIT_PER_MIN
        verdicts[per_min] = doc["en1005_middle_zone"]
    assert list(verdicts.values()) == ["acceptable", "not acceptable"]


def test_live_results_rom_reset_and_zone_time() -> None:
    from threedarm_gui.core import quaternion as qt

    live = LiveResults("right")
    assert live.rula_scores() is None and live.zone is None
    t = np.arange(0.0, 10.0, 0.01)
    abd = np.where(t < 6.0, 10.0, 70.0)  # 6 s acceptable, then 4 s not acceptable
    q_u = qt.from_rotvec(np.outer(np.radians(abd), [1.0, 0.0, 0.0]))
    for i in range(0, t.size, 7):  # in uneven chunks, like poses arriving live
        live.update(t[i : i + 7], q_u[i : i + 7], q_u[i : i + 7])
    assert live.zone == "not acceptable"
    assert live.zone_s[0] == pytest.approx(6.0, abs=0.02)
    assert live.zone_s[2] == pytest.approx(3.99, abs=0.02)
    assert live.rom_max["shoulder_abduction"] == pytest.approx(70.0)
    assert live.rom_min["shoulder_abduction"] == pytest.approx(10.0)
    assert live.current["upper_arm_inclination"] == pytest.approx(70.0)
    assert live.rula_scores() == (4, 2)  # 45-90° (3) + abducted (1); elbow straight (2)
    live.reset()
    assert live.rom_max == {} and sum(live.zone_s) == 0.0
    live.update(t[:1] + 20.0, q_u[:1], q_u[:1])
    assert live.rom_max["shoulder_abduction"] == pytest.approx(10.0)
    assert live.zone_fractions()["acceptable"] == 0.0  # no interval yet after the reset


@pytest.mark.parametrize("side", ["right", "left"])
def test_protocol_repetitions(side: str) -> None:
    # Test 1 (abduction 90°), Test 2 (flexion 90°), Test 3 (flexion 90°, sweep to the side,
    # descent in the coronal plane): three elevations, two of them through abduction and
    # two through flexion; the elbow stays straight.
    from threedarm_gui.sim import MovementSpec, simulate

    sim = simulate(SimConfig(movement=MovementSpec(kind="protocol"), side=side, seed=5))
    res = process_session(sim.streams, TrackerConfig(side=side))
    a = joint_angles(res.q_upper, res.q_lower, side).as_dict()
    s = summarise("protocol", res.t, a, res.t > 10.0)
    counts = {k: v.count for k, v in s.repetitions.items()}
    assert counts["upper_arm_inclination"] == 3
    assert counts["shoulder_elevation"] == 3
    assert counts["shoulder_abduction"] == 2
    assert counts["shoulder_flexion"] == 2
    assert counts["elbow_flexion"] == 0
    assert s.rom["shoulder_elevation"].max == pytest.approx(90.0, abs=2.0)


def _threads_of_repetitions(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Turn the threads on for series of 1000 samples and up; the returned list fills with
    the name of the thread of each ``repetitions`` call."""
    from threedarm_gui.core import range_of_motion, second_thread

    monkeypatch.setattr(range_of_motion, "PARALLEL_MIN_SAMPLES", 1000)
    monkeypatch.setattr(second_thread, "allowed", lambda: True)  # (on one CPU too)
    names: list[str] = []
    real = range_of_motion.repetitions

    def spy(*args: object) -> object:
        names.append(threading.current_thread().name)
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(range_of_motion, "repetitions", spy)
    return names


def test_long_series_find_their_repetitions_in_threads_as_one_by_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from threedarm_gui.core import range_of_motion

    rng = np.random.default_rng(8)
    t = np.arange(40_000) * 0.01
    angles = {
        f"a{i}": 40.0 * np.sin(t * rng.uniform(0.5, 2.0)) + rng.normal(0.0, 1.0, t.size)
        for i in range(5)
    }
    angles["a2"][1000:1500] = np.nan  # a gap: that angle's own time steps
    mask = t > 3.0
    monkeypatch.setattr(range_of_motion, "PARALLEL_MIN_SAMPLES", 1 << 40)
    one = summarise("x", t, angles, mask).to_json()
    calls = _threads_of_repetitions(monkeypatch)
    threaded = summarise("x", t, angles, mask).to_json()
    assert len(calls) == 5 and all(name.startswith("repetitions") for name in calls)
    assert all(one["repetitions"][k]["count"] > 10 for k in angles)
    assert threaded == one


def test_session_metrics_of_a_long_session_in_threads_as_in_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The hours' exposure beside the summary, the repetitions two at once: the same JSON
    as with every step one after the other."""
    from threedarm_gui.core import quaternion as qt
    from threedarm_gui.core import range_of_motion
    from threedarm_gui.core.session_metrics import session_metrics

    rng = np.random.default_rng(9)
    n = 30_000
    t = np.arange(n) * 0.25  # 2 h 5 min at 4 Hz: three hourly windows
    qu = qt.from_rotvec(np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0))
    ql = qt.multiply(qu, qt.from_rotvec(rng.normal(0.0, 0.3, (n, 3))))
    a = joint_angles(qu, ql)
    tracked = t >= 10.0
    monkeypatch.setattr(range_of_motion, "PARALLEL_MIN_SAMPLES", 1 << 40)
    one = session_metrics(t, a, tracked)
    names = _threads_of_repetitions(monkeypatch)
    threaded = session_metrics(t, a, tracked)
    assert any(name.startswith("repetitions") for name in names)
    assert len(one["exposure"]["per_hour"]) == 3
    assert threaded == one
