"""Simulated sensors: one simulated person wearing two IMUs, streamed in real time.

One ``SimulatedArm`` owns an arm simulator (``threedarm_gui.sim.ArmSimulator``) and two
``SimulatedSource`` objects (upper, lower) that share it. While any source is started, an
asyncio task advances the simulator to the current session time every ``tick_s`` and hands
each new sample to the sink of its sensor. Session time is ``(clock() − t0) · time_scale`` s:
tests and benchmarks run faster than real time by raising ``time_scale`` (or drive time by
hand with ``autorun=False`` and ``pump``), so nothing has to sleep through a 10 s recording.

``act(movement)`` makes the simulated person do something else from now on (the calibration
wizard asks for "still", "swing" with deliberate mistakes, then "free" movement): a new
simulator is started whose clock is offset to the current session time. Every movement of
the simulator begins with the arm hanging down, so the arm returns to the calibration pose
when a new scenario starts.

The simulator is built when the arm is created (and at each ``act``), not when a source
starts or on the first sample: importing its package and loading the compiled kernels of its
first readings take ~2 s the first time in a process. Done on start, they delayed the first
samples, so a recorder's file lagged its own clock by that much.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from threedarm_gui.core.samples import LOWER, UPPER, ImuSample
from threedarm_gui.core.segment_lengths import DEFAULT_LOWER_LENGTH_M, DEFAULT_UPPER_LENGTH_M
from threedarm_gui.devices.base import (
    DeviceInfo,
    DeviceState,
    DeviceStatus,
    Discovery,
    SampleSource,
)
from threedarm_gui.devices.driven_source import DrivenSource

log = logging.getLogger(__name__)

#: Movements the simulated person can act out (names of ``threedarm_gui.sim`` movements).
MOVEMENTS: tuple[str, ...] = (
    "still",
    "swing",
    "protocol",
    "free",
    "test1",
    "test2",
    "test3",
    "flexpron",
)


class Simulator(Protocol):
    """What the source needs of ``threedarm_gui.sim.ArmSimulator``."""

    def advance(self, t_end_s: float) -> list[ImuSample]: ...


@dataclass(frozen=True)
class Scenario:
    """What the simulated person does: a simulator movement and its extra parameters.

    ``params`` go to ``SimConfig`` as keyword arguments (e.g. swing amplitude, plane tilt,
    elbow bent, still-pose sway: the wizard uses them to act out bad executions).
    """

    movement: str = "free"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SimSettings:
    """The simulated person and sensors: rate in Hz, segment lengths in m, side, seed."""

    rate_hz: float = 100.0
    upper_length_m: float = DEFAULT_UPPER_LENGTH_M
    lower_length_m: float = DEFAULT_LOWER_LENGTH_M
    side: str = "right"
    seed: int = 0


SimulatorFactory = Callable[[SimSettings, Scenario], Simulator]


def default_simulator_factory(settings: SimSettings, scenario: Scenario) -> Simulator:
    """Build ``threedarm_gui.sim.ArmSimulator`` for a scenario (imported lazily).

    ``scenario.params`` are sorted by name: ``SwingParams`` fields (``amplitude_deg``,
    ``plane_tilt_deg``, ``elbow_bent_deg``, ``still_sway_deg``…) go to the swing,
    ``MovementSpec`` fields (``still_s``, ``sway_deg``, ``free_after``, ``free_speed``) to
    the movement, anything else (``mounting``, ``sensors``, ``heading_deg``…) to ``SimConfig``.
    """
    # Imported here, not with this module: the app starts even if the simulator fails to import.
    from threedarm_gui import sim

    swing_keys = {f.name for f in dataclasses.fields(sim.SwingParams)}
    spec_keys = {f.name for f in dataclasses.fields(sim.MovementSpec)} - {"kind", "swing"}
    swing = {k: v for k, v in scenario.params.items() if k in swing_keys}
    spec = {k: v for k, v in scenario.params.items() if k in spec_keys}
    rest = {k: v for k, v in scenario.params.items() if k not in swing_keys | spec_keys}
    movement = sim.MovementSpec(kind=scenario.movement, swing=sim.SwingParams(**swing), **spec)
    cfg = sim.SimConfig(
        movement=movement,
        rate_hz=settings.rate_hz,
        upper_length_m=settings.upper_length_m,
        lower_length_m=settings.lower_length_m,
        side=settings.side,
        seed=settings.seed,
        **rest,
    )
    return sim.ArmSimulator(cfg)


class SimulatedArm:
    """One simulated person with an upper and a lower sensor, streamed on the session clock.

    The simulator of ``scenario`` is built here (see the module docstring).
    ``time_scale``: session seconds per wall-clock second; ``clock``: wall clock in s
    (``time.monotonic``); ``autorun``: when False no task runs and ``pump(t)`` must be
    called to advance the session clock (tests).
    """

    def __init__(
        self,
        settings: SimSettings | None = None,
        scenario: Scenario | None = None,
        *,
        time_scale: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        tick_s: float = 0.01,
        autorun: bool = True,
        simulator_factory: SimulatorFactory = default_simulator_factory,
    ) -> None:
        if time_scale <= 0:
            raise ValueError(f"time_scale must be positive, got {time_scale}")
        self.settings = settings or SimSettings()
        self._time_scale = time_scale
        self._clock = clock
        self._tick_s = tick_s
        self._autorun = autorun
        self._factory = simulator_factory
        self._scenario = scenario or Scenario()
        self._offset_s = 0.0  # session time at which the current simulator's t = 0
        self._t0_wall: float | None = None
        self._t_session = 0.0  # session time up to which samples were produced
        self._sim = self._new_simulator()
        self._task: asyncio.Task[None] | None = None
        self._error: BaseException | None = None
        self.sources: dict[str, SimulatedSource] = {
            name: SimulatedSource(self, name) for name in (UPPER, LOWER)
        }

    @property
    def time_scale(self) -> float:
        """Session seconds per wall-clock second."""
        return self._time_scale

    @time_scale.setter
    def time_scale(self, value: float) -> None:
        if value <= 0:
            raise ValueError(f"time_scale must be positive, got {value}")
        if self._t0_wall is not None:  # keep the session clock continuous
            now = self.now_s()
            self._t0_wall = self._clock() - now / value
        self._time_scale = value

    @property
    def simulator_factory(self) -> SimulatorFactory:
        """Builds the simulator of each scenario (the calibration wizard installs one that
        also acts out swapped sensors and an out-of-plane swing); used from the next act,
        or at once while no sample has been produced yet."""
        return self._factory

    @simulator_factory.setter
    def simulator_factory(self, factory: SimulatorFactory) -> None:
        self._factory = factory
        if not self._advanced:
            self._sim = self._new_simulator()

    # -- scenario -----------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def session_time_s(self) -> float:
        """Session time (s) up to which samples have been delivered."""
        return self._t_session

    def act(self, movement: str, **params: Any) -> None:
        """From now on, act out ``movement`` (one of ``MOVEMENTS``) with ``params``."""
        if movement not in MOVEMENTS:
            raise ValueError(f"unknown movement {movement!r}; known: {', '.join(MOVEMENTS)}")
        self._scenario = Scenario(movement, dict(params))
        self._sim = self._new_simulator()
        log.info("simulated person now does %r %s", movement, params)

    # -- streaming ----------------------------------------------------------------------
    @property
    def _advanced(self) -> bool:
        """True once the simulator has been advanced (``pump`` never moves time back)."""
        return self._t_session > 0.0

    def _new_simulator(self) -> Simulator:
        """The simulator of the current scenario, ready to stream; sets the session time of
        its t = 0."""
        if self._advanced:
            # Start the new scenario one sample period after the last delivered sample.
            self._offset_s = self._t_session + 1.0 / self.settings.rate_hz
        else:
            self._offset_s = 0.0
        sim = self._factory(self.settings, self._scenario)
        # No sample is due before t = 0, but asking makes ``ArmSimulator`` compute its first
        # block of samples, loading the compiled kernels its readings go through.
        sim.advance(-math.inf)
        return sim

    def now_s(self) -> float:
        """Current session time from the wall clock (s)."""
        if self._t0_wall is None:
            return self._t_session
        return (self._clock() - self._t0_wall) * self._time_scale

    def pump(self, t_session_s: float | None = None) -> int:
        """Produce and deliver every sample up to ``t_session_s`` (default: now); returns
        how many samples were produced."""
        target = self.now_s() if t_session_s is None else t_session_s
        if target <= self._t_session:
            return 0
        samples = self._sim.advance(target - self._offset_s)
        self._t_session = target
        offset = self._offset_s  # a sink may call act() meanwhile: that offset is the next's
        for s in samples:
            if offset:
                s = replace(s, t=s.t + offset)
            src = self.sources.get(s.sensor)
            if src is not None:
                src._deliver(s)
        return len(samples)

    def _source_started(self) -> None:
        if self._t0_wall is None:
            self._t0_wall = self._clock() - self._t_session / self._time_scale
        if self._autorun and self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run())

    async def _source_stopped(self) -> None:
        if any(s.streaming for s in self.sources.values()):
            return
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._t0_wall = None  # the session clock pauses while nothing streams

    async def _run(self) -> None:
        try:
            while True:
                self.pump()
                await asyncio.sleep(self._tick_s)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # shown in the sensors panel, never lost in the task
            log.exception("simulator failed")
            self._error = exc
            for src in self.sources.values():
                src._fail(f"simulator failed: {exc}")


class SimulatedSource(DrivenSource):
    """One simulated sensor (``upper`` or ``lower``) of a ``SimulatedArm``."""

    def __init__(self, arm: SimulatedArm, sensor: str) -> None:
        super().__init__(arm, sensor, DeviceStatus(battery_pct=100, rssi=-45))
        self.arm = arm
        self.info = DeviceInfo(id=f"sim:{sensor}", name=f"Simulated {sensor} sensor", driver="sim")
        self._times: deque[float] = deque(maxlen=400)
        self._last_t: float | None = None

    async def connect(self) -> None:
        self._status.state = DeviceState.CONNECTING
        await asyncio.sleep(0)
        await super().connect()

    def status(self) -> DeviceStatus:
        st = self._status
        if len(self._times) >= 2 and self._times[-1] > self._times[0]:
            st.rate_hz = (len(self._times) - 1) / (self._times[-1] - self._times[0])
        return replace(st, gaps=list(st.gaps))

    def _count(self, sample: ImuSample) -> None:
        st = self._status
        if self._last_t is not None:
            # Samples the simulator dropped (packet loss) show up as gaps in the timing.
            period = 1.0 / self.arm.settings.rate_hz
            missing = round((sample.t - self._last_t) / period) - 1
            if missing > 0:
                st.lost += missing
        self._last_t = sample.t
        st.received += 1
        self._times.append(sample.t)


class SimulatedDiscovery(Discovery):
    """Finds the two simulated sensors of one shared ``SimulatedArm``."""

    def __init__(self, arm: SimulatedArm | None = None) -> None:
        self._arm = arm

    @property
    def arm(self) -> SimulatedArm:
        if self._arm is None:
            self._arm = SimulatedArm()
        return self._arm

    async def discover(self, timeout_s: float = 5.0) -> list[DeviceInfo]:
        return [src.info for src in self.arm.sources.values()]

    def open(self, info: DeviceInfo, sensor: str) -> SampleSource:
        for src in self.arm.sources.values():
            if src.info.id == info.id:
                if src.sensor != sensor:
                    raise ValueError(f"{info.name} is simulated as the {src.sensor} sensor")
                return src
        raise ValueError(f"no simulated device {info.id!r}")
