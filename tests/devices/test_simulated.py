"""The simulated sensors: real-time streaming on an injected clock, scenario switching,
status counters; with a stand-in simulator (plumbing) and with the real one."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from threedarm_gui.core.samples import ImuSample
from threedarm_gui.devices.base import DeviceState
from threedarm_gui.devices.simulated import (
    Scenario,
    SimSettings,
    SimulatedArm,
    SimulatedDiscovery,
)


class CountingSim:
    """Stand-in simulator: both sensors at ``rate`` Hz, every k-th upper sample dropped."""

    def __init__(self, settings: SimSettings, scenario: Scenario, drop_every: int = 0) -> None:
        self.rate = settings.rate_hz
        self.k = 0
        self.scenario = scenario
        self.drop_every = drop_every

    def advance(self, t_end_s: float) -> list[ImuSample]:
        out = []
        while self.k / self.rate <= t_end_s:
            t = self.k / self.rate
            for sensor in ("upper", "lower"):
                if sensor == "upper" and self.drop_every and self.k % self.drop_every == 5:
                    continue
                out.append(ImuSample(t, sensor, (0.0, 0.0, 9.81 + self.k), (0, 0, 0), (0, 20, -44)))
            self.k += 1
        return out


def manual_arm(**kw: object) -> SimulatedArm:
    return SimulatedArm(
        SimSettings(rate_hz=100.0),
        autorun=False,
        simulator_factory=lambda s, sc: CountingSim(s, sc, **kw),  # type: ignore[arg-type]
    )


async def _connect(arm: SimulatedArm, got: dict[str, list[ImuSample]]) -> None:
    for src in arm.sources.values():
        await src.connect()
    for name, src in arm.sources.items():  # start both before the task first runs
        await src.start(got.setdefault(name, []).append)


def test_pump_delivers_every_sample_in_time_order_to_its_own_sink() -> None:
    arm = manual_arm()
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    arm.pump(1.0)
    arm.pump(2.5)
    for name in ("upper", "lower"):
        ts = [s.t for s in got[name]]
        assert len(ts) == 251  # t = 0.00 … 2.50 at 100 Hz
        assert all(b > a for a, b in itertools.pairwise(ts))
        assert all(s.sensor == name for s in got[name])
    st = arm.sources["upper"].status()
    assert st.state == DeviceState.STREAMING
    assert st.received == 251
    assert st.rate_hz == pytest.approx(100.0, rel=1e-6)


def test_lost_samples_are_counted_from_timing_gaps() -> None:
    arm = manual_arm(drop_every=10)
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    arm.pump(0.995)  # k = 0..99: upper drops k = 5, 15, …, 95
    assert arm.sources["upper"].status().lost == 10
    assert arm.sources["upper"].status().received == 90
    assert arm.sources["lower"].status().lost == 0


def test_act_switches_scenario_at_the_current_session_time() -> None:
    made: list[Scenario] = []

    def factory(s: SimSettings, sc: Scenario) -> CountingSim:
        made.append(sc)
        return CountingSim(s, sc)

    arm = SimulatedArm(SimSettings(rate_hz=100.0), autorun=False, simulator_factory=factory)
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    arm.pump(1.0)
    arm.act("swing", amplitude_deg=30.0)
    arm.pump(2.0)
    assert [m.movement for m in made] == ["free", "swing"]
    assert made[1].params == {"amplitude_deg": 30.0}
    ts = [s.t for s in got["upper"]]
    assert all(b > a for a, b in itertools.pairwise(ts)), "time must stay monotonic"
    assert ts[-1] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="unknown movement"):
        arm.act("juggling")


def test_real_time_task_follows_a_scaled_clock() -> None:
    """With ``time_scale`` 50, 0.2 s of wall clock make 10 s of session samples."""

    async def run() -> dict[str, list[ImuSample]]:
        arm = SimulatedArm(
            SimSettings(rate_hz=100.0),
            time_scale=50.0,
            simulator_factory=lambda s, sc: CountingSim(s, sc),
        )
        got: dict[str, list[ImuSample]] = {}
        await _connect(arm, got)
        while arm.session_time_s < 10.0:
            await asyncio.sleep(0.01)
        for src in arm.sources.values():
            await src.stop()
        n = len(got["upper"])
        await asyncio.sleep(0.05)
        assert len(got["upper"]) == n, "nothing is delivered after stop"
        return got

    got = asyncio.run(asyncio.wait_for(run(), 20.0))
    assert len(got["upper"]) >= 1000
    assert len(got["upper"]) == len(got["lower"])


def test_discovery_lists_and_opens_the_two_simulated_sensors() -> None:
    disc = SimulatedDiscovery(manual_arm())
    infos = asyncio.run(disc.discover())
    assert [i.id for i in infos] == ["sim:upper", "sim:lower"]
    assert disc.open(infos[0], "upper").info.driver == "sim"
    with pytest.raises(ValueError):
        disc.open(infos[0], "lower")


def test_the_real_simulator_streams_physical_samples() -> None:
    """The default factory drives ``threedarm_gui.sim.ArmSimulator`` (still pose first)."""
    arm = SimulatedArm(SimSettings(rate_hz=100.0, seed=3), Scenario("free"), autorun=False)
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    arm.pump(2.0)
    assert 190 <= len(got["upper"]) <= 202
    # Still pose, arm down, sensor aligned: the accelerometer reads about +g overall.
    acc = got["upper"][50].acc
    assert 9.0 < sum(a * a for a in acc) ** 0.5 < 10.6


def test_changing_the_time_scale_keeps_the_session_clock_continuous() -> None:
    now = [100.0]
    arm = SimulatedArm(
        SimSettings(rate_hz=100.0),
        clock=lambda: now[0],
        autorun=False,
        simulator_factory=lambda s, sc: CountingSim(s, sc),
    )
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    now[0] = 102.0
    assert arm.now_s() == pytest.approx(2.0)
    arm.time_scale = 5.0
    assert arm.now_s() == pytest.approx(2.0)
    now[0] = 103.0
    assert arm.now_s() == pytest.approx(7.0)
    with pytest.raises(ValueError):
        arm.time_scale = 0.0


def test_the_simulator_is_ready_with_the_arm_so_the_first_samples_arrive_on_time() -> None:
    """Building the simulator and computing its first samples take ~2 s the first time
    (imports, compiled kernels): done on start or on the first sample, they delayed the
    first samples (a recorder's file then lagged its clock by that much, which a kill lost).
    """
    now = [100.0]
    built: list[Scenario] = []

    class SlowFirstSamples(CountingSim):
        first = True

        def advance(self, t_end_s: float) -> list[ImuSample]:
            if self.first:
                now[0] += 1.0  # the clock moves on while kernels load
                self.first = False
            return super().advance(t_end_s)

    def slow_factory(s: SimSettings, sc: Scenario) -> CountingSim:
        now[0] += 1.0  # the clock moves on while the simulator is built
        built.append(sc)
        return SlowFirstSamples(s, sc)

    arm = SimulatedArm(
        SimSettings(rate_hz=100.0),
        clock=lambda: now[0],
        autorun=False,
        simulator_factory=slow_factory,
    )
    assert len(built) == 1, "the simulator exists once the arm does"
    t_start = now[0]
    lag_s: list[float] = []  # caller's time since start() at delivery − the sample's time

    async def start() -> None:
        for src in arm.sources.values():
            await src.connect()
            await src.start(lambda smp: lag_s.append(now[0] - t_start - smp.t))

    asyncio.run(start())
    for k in range(1, 11):
        now[0] = t_start + 0.1 * k
        arm.pump()
    assert len(built) == 1, "starting does not build another"
    assert len(lag_s) == 2 * 101  # t = 0.0 … 1.0 s of both sensors
    assert max(lag_s) <= 0.1 + 1e-9, "every sample arrives within one pump of its time"


def test_a_factory_or_movement_set_before_streaming_drives_the_first_samples() -> None:
    """Before any sample the simulator is rebuilt from t = 0: the factory installed (or the
    movement acted) after creating the arm is the one that streams first."""
    made: list[tuple[str, str]] = []

    def factory(tag: str) -> object:
        def build(s: SimSettings, sc: Scenario) -> CountingSim:
            made.append((tag, sc.movement))
            return CountingSim(s, sc)

        return build

    arm = SimulatedArm(
        SimSettings(rate_hz=100.0),
        autorun=False,
        simulator_factory=factory("default"),  # type: ignore[arg-type]
    )
    arm.simulator_factory = factory("installed")  # type: ignore[assignment]
    arm.act("swing")
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_connect(arm, got))
    arm.pump(1.0)
    assert made == [("default", "free"), ("installed", "free"), ("installed", "swing")]
    assert got["upper"][0].t == 0.0
    arm.simulator_factory = factory("later")  # type: ignore[assignment]
    assert made[-1][0] == "installed", "once streaming, a new factory waits for the next act"
    arm.act("still")
    assert made[-1] == ("later", "still")
