"""Replay of a saved session as live sources: the same interface as real sensors.

A ``ReplayPlayer`` holds the streams of one session (``threedarm_gui.storage.read_session``)
and one ``ReplaySource`` per sensor. While started, an asyncio task delivers every sample
whose time has come on the replay clock, ``position = t_start + (clock() − t0) · speed`` s,
in time order per sensor. ``pause``/``resume``/``seek``/``speed`` control the clock;
``autorun=False`` with ``pump(t)`` drives it by hand (tests check the delivered samples
against the file sample by sample).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from threedarm_gui.core.samples import ImuSample, SensorStream
from threedarm_gui.devices.base import (
    DeviceInfo,
    DeviceStatus,
    Discovery,
    SampleSource,
)
from threedarm_gui.devices.driven_source import DrivenSource

log = logging.getLogger(__name__)


class ReplayPlayer:
    """Plays ``streams`` (sensor name → ``SensorStream``) back on a controllable clock."""

    def __init__(
        self,
        streams: dict[str, SensorStream],
        *,
        name: str = "session",
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        tick_s: float = 0.01,
        autorun: bool = True,
        loop_at_end: bool = False,
    ) -> None:
        if not streams:
            raise ValueError("a replay needs at least one sensor stream")
        self.streams = streams
        self.name = name
        self._speed = speed
        self._clock = clock
        self._tick_s = tick_s
        self._autorun = autorun
        self.loop_at_end = loop_at_end
        self.t_start = min(float(s.t[0]) for s in streams.values() if len(s))
        self.t_end = max(float(s.t[-1]) for s in streams.values() if len(s))
        self._position = self.t_start
        self._paused = False
        self._t0_wall: float | None = None
        self._pos_at_t0 = self._position
        self._next = dict.fromkeys(streams, 0)  # index of the next sample per sensor
        self._task: asyncio.Task[None] | None = None
        self.sources = {name_: ReplaySource(self, name_) for name_ in streams}

    @staticmethod
    def from_file(path: str | Path, **kwargs: object) -> ReplayPlayer:
        """Open a session CSV (validated by the storage reader)."""
        from threedarm_gui.storage import read_session

        session = read_session(Path(path))
        return ReplayPlayer(session.streams, name=Path(path).stem, **kwargs)  # type: ignore[arg-type]

    # -- clock ----------------------------------------------------------------------------
    @property
    def speed(self) -> float:
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        if value <= 0:
            raise ValueError(f"speed must be positive, got {value}")
        self._rebase()
        self._speed = value

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def finished(self) -> bool:
        return all(self._next[k] >= len(s) for k, s in self.streams.items())

    def position_s(self) -> float:
        """Current replay time on the session clock (s)."""
        if self._paused or self._t0_wall is None:
            return self._position
        return self._pos_at_t0 + (self._clock() - self._t0_wall) * self._speed

    def _rebase(self) -> None:
        self._position = min(self.position_s(), self.t_end)
        self._pos_at_t0 = self._position
        self._t0_wall = self._clock() if self._t0_wall is not None else None

    def pause(self) -> None:
        self._rebase()
        self._paused = True

    def resume(self) -> None:
        self._paused = False
        self._pos_at_t0 = self._position
        if self._t0_wall is not None:
            self._t0_wall = self._clock()

    def seek(self, t_s: float) -> None:
        """Jump to session time ``t_s``: the next delivered samples are those after it."""
        t = min(max(t_s, self.t_start - 1e-9), self.t_end)
        for k, s in self.streams.items():
            self._next[k] = int(np.searchsorted(s.t, t, side="right"))
        self._position = t
        self._pos_at_t0 = t
        if self._t0_wall is not None:
            self._t0_wall = self._clock()

    # -- delivery -------------------------------------------------------------------------
    def pump(self, t_s: float | None = None) -> int:
        """Deliver every sample with time ≤ ``t_s`` (default: the clock); returns the count."""
        target = self.position_s() if t_s is None else t_s
        self._position = target
        delivered = 0
        for k, s in self.streams.items():
            i0 = self._next[k]
            i1 = int(np.searchsorted(s.t, target, side="right"))
            if i1 <= i0:
                continue
            src = self.sources[k]
            for i in range(i0, i1):
                src._deliver(_sample(s, k, i))
            self._next[k] = i1
            delivered += i1 - i0
        if self.finished and self.loop_at_end:
            self.seek(self.t_start - 1.0)
        return delivered

    def _source_started(self) -> None:
        if self._t0_wall is None:
            self._t0_wall = self._clock()
            self._pos_at_t0 = self._position
        if self._autorun and self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run())

    async def _source_stopped(self) -> None:
        if any(s.streaming for s in self.sources.values()):
            return
        self._rebase()
        self._t0_wall = None
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def _run(self) -> None:
        try:
            while True:
                if not self._paused:
                    self.pump()
                await asyncio.sleep(self._tick_s)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # reported through every source's status
            log.exception("replay failed")
            for src in self.sources.values():
                src._fail(f"replay failed: {exc}")


def _sample(s: SensorStream, sensor: str, i: int) -> ImuSample:
    a, g, m = s.acc[i], s.gyr[i], s.mag[i]
    return ImuSample(
        float(s.t[i]),
        sensor,
        (float(a[0]), float(a[1]), float(a[2])),
        (float(g[0]), float(g[1]), float(g[2])),
        (float(m[0]), float(m[1]), float(m[2])),
        {k: float(v[i]) for k, v in s.extra.items()},
    )


class ReplaySource(DrivenSource):
    """One sensor of a replayed session."""

    def __init__(self, player: ReplayPlayer, sensor: str) -> None:
        super().__init__(player, sensor, DeviceStatus())
        self.player = player
        self.info = DeviceInfo(
            id=f"replay:{player.name}:{sensor}",
            name=f"Replay {sensor} ({player.name})",
            driver="replay",
        )

    def status(self) -> DeviceStatus:
        s = self.player.streams[self.sensor]
        if len(s) >= 2:
            self._status.rate_hz = (len(s) - 1) / float(s.t[-1] - s.t[0])
        return replace(self._status, gaps=list(self._status.gaps))


class ReplayDiscovery(Discovery):
    """Offers the sensors of one opened session as devices."""

    def __init__(self, player: ReplayPlayer) -> None:
        self.player = player

    async def discover(self, timeout_s: float = 5.0) -> list[DeviceInfo]:
        return [src.info for src in self.player.sources.values()]

    def open(self, info: DeviceInfo, sensor: str) -> SampleSource:
        for src in self.player.sources.values():
            if src.info.id == info.id:
                return src
        raise ValueError(f"no replayed device {info.id!r}")
