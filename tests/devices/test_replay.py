"""Replay of a saved session as live sources: every sample, in order, on a controllable clock."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from threedarm_gui.core.samples import ImuSample, SensorStream
from threedarm_gui.devices.base import DeviceState
from threedarm_gui.devices.replay import ReplayDiscovery, ReplayPlayer


def streams() -> dict[str, SensorStream]:
    rng = np.random.default_rng(1)
    out = {}
    for name, rate, phase in (("upper", 100.0, 0.0), ("lower", 97.0, 0.0031)):
        t = phase + np.arange(300) / rate
        out[name] = SensorStream(
            t, rng.normal(size=(300, 3)), rng.normal(size=(300, 3)), rng.normal(size=(300, 3)),
            {"seq": np.arange(300, dtype=float)},
        )  # fmt: skip
    return out


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


async def _start(player: ReplayPlayer, got: dict[str, list[ImuSample]]) -> None:
    for src in player.sources.values():
        await src.connect()
    for name, src in player.sources.items():
        await src.start(got.setdefault(name, []).append)


def test_every_sample_is_delivered_exactly_as_in_the_file() -> None:
    st = streams()
    player = ReplayPlayer(st, autorun=False)
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_start(player, got))
    for t in np.arange(0.0, 3.2, 0.137):
        player.pump(float(t))
    assert player.finished
    for name, s in st.items():
        back = SensorStream.from_samples(got[name])
        np.testing.assert_array_equal(back.t, s.t)
        np.testing.assert_array_equal(back.acc, s.acc)
        np.testing.assert_array_equal(back.gyr, s.gyr)
        np.testing.assert_array_equal(back.mag, s.mag)
        assert [x.extra["seq"] for x in got[name]] == list(range(300))
    assert player.sources["upper"].status().received == 300
    assert player.sources["upper"].status().rate_hz == pytest.approx(100.0)


def test_clock_speed_pause_and_seek() -> None:
    clock = FakeClock()
    player = ReplayPlayer(streams(), clock=clock, autorun=False, speed=2.0)
    got: dict[str, list[ImuSample]] = {}
    asyncio.run(_start(player, got))
    clock.now = 0.5  # 1.0 s of session at 2×
    player.pump()
    assert got["upper"][-1].t == pytest.approx(1.0)
    player.pause()
    clock.now = 5.0
    assert player.pump() == 0
    player.resume()
    player.speed = 1.0
    clock.now = 5.5
    player.pump()
    assert got["upper"][-1].t == pytest.approx(1.5)
    player.seek(0.2)
    n = len(got["upper"])
    clock.now = 5.6
    player.pump()
    assert got["upper"][n].t == pytest.approx(0.21)  # replays from the seek point
    with pytest.raises(ValueError):
        player.speed = 0.0


def test_real_time_task_and_discovery() -> None:
    async def run() -> dict[str, list[ImuSample]]:
        player = ReplayPlayer(streams(), speed=40.0)
        disc = ReplayDiscovery(player)
        infos = await disc.discover()
        assert {i.driver for i in infos} == {"replay"}
        got: dict[str, list[ImuSample]] = {}
        await _start(player, got)
        assert player.sources["upper"].status().state == DeviceState.STREAMING
        while not player.finished:
            await asyncio.sleep(0.01)
        for src in player.sources.values():
            await src.disconnect()
        assert player.sources["lower"].status().state == DeviceState.DISCONNECTED
        return got

    got = asyncio.run(asyncio.wait_for(run(), 20.0))
    assert len(got["upper"]) == 300 and len(got["lower"]) == 300


def test_an_empty_replay_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one"):
        ReplayPlayer({})
