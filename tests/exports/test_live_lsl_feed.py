"""The live LSL feed without sockets: what it stamps, what it counts as latency, and that it
pushes each pose once (a fake outlet stands in for pylsl's)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest

from tests.tracking.test_results_feed import ramp_poses
from threedarm_gui.core import pose_layout as col
from threedarm_gui.exports import live_lsl_feed, lsl_outlet


class FakeOutlet:
    instances: ClassVar[list[FakeOutlet]] = []

    def __init__(self, **kw: Any) -> None:
        self.kw = kw
        self.stamps: list[float] = []
        self.closed = False
        FakeOutlet.instances.append(self)

    def push(self, poses: list[Any], *, live: bool = True) -> list[bool]:
        sent = [bool(np.isfinite(p.elbow).all()) for p in poses]
        to_lsl = self.kw["session_to_lsl"]
        self.stamps += [to_lsl(p.t) for p, ok in zip(poses, sent, strict=True) if ok]
        return sent

    def close(self) -> None:
        self.closed = True


class Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def fake_outlet(monkeypatch: pytest.MonkeyPatch) -> type[FakeOutlet]:
    FakeOutlet.instances = []
    monkeypatch.setattr(lsl_outlet, "MoCapOutlet", FakeOutlet)
    return FakeOutlet


def test_latency_is_push_time_minus_arrival_on_the_lsl_clock(
    fake_outlet: type[FakeOutlet],
) -> None:
    lsl, wall = Clock(1000.0), Clock(5.0)  # the LSL clock is 995 s ahead of the wall clock
    feed = live_lsl_feed.LslFeed(lsl_clock=lsl, wall_clock=wall)
    feed.start("right")
    rows = ramp_poses(0.05)  # t = 0 … 0.05 s
    # Sample t arrived at wall 5.0 + t + 0.004 (4 ms delivery), i.e. LSL 995 + that.
    rows[:, col.ARRIVAL] = 5.0 + rows[:, col.T] + 0.004
    lsl.t = 995.0 + 5.0 + 0.05 + 0.004 + 0.002  # pushed 2 ms after the last one arrived
    wall.t = lsl.t - 995.0
    assert feed.push_rows(rows) == len(rows)
    # Latency: from each row's arrival to the push; the newest row waited 2 ms.
    np.testing.assert_allclose(list(feed.latencies_s), 0.002 + (0.05 - rows[:, col.T]), atol=1e-9)
    # Stamps: the sample clock shifted by the least delayed arrival (4 ms here).
    np.testing.assert_allclose(
        fake_outlet.instances[0].stamps, 995.0 + 5.0 + 0.004 + rows[:, col.T], atol=1e-9
    )
    t, _, arrival, pushed = feed.records[-1]
    assert t == rows[-1, col.T] and pushed == lsl.t and arrival == pytest.approx(lsl.t - 0.002)


def test_held_poses_are_sent_but_not_timed_and_each_pose_goes_once(
    fake_outlet: type[FakeOutlet],
) -> None:
    feed = live_lsl_feed.LslFeed(lsl_clock=Clock(10.0), wall_clock=Clock(10.0))
    assert feed.push_rows(ramp_poses(0.1)) == 0  # not started: nothing, no outlet
    assert fake_outlet.instances == []
    feed.start("right")
    rows = ramp_poses(1.0)
    rows[:, col.ARRIVAL] = rows[:, col.T]
    held = rows[:, col.T] < 0.5
    rows[3, col.ELBOW] = np.nan  # not sent (LSL has no missing values)
    assert feed.push_rows(rows[:60], held[:60]) == 59
    assert feed.push_rows(rows[:70], held[:70]) == 10  # rows already sent are skipped
    assert feed.push_rows(rows[70:], held[70:]) == len(rows) - 70
    assert feed.pushed == len(rows) - 1
    assert feed.held == int(held.sum()) - 1
    assert len(feed.held_stamps) == feed.held
    assert len(feed.latencies_s) == int((~held).sum())
    stamps = fake_outlet.instances[0].stamps
    assert len(stamps) == len(rows) - 1 and np.all(np.diff(stamps) > 0)
    # every stamp sent is either a held pose's or a live pose's record, once
    assert list(feed.held_stamps) + [r[1] for r in feed.records] == list(stamps)


def test_a_new_connection_restarts_the_clock_and_a_new_side_the_outlet(
    fake_outlet: type[FakeOutlet],
) -> None:
    feed = live_lsl_feed.LslFeed(lsl_clock=Clock(100.0), wall_clock=Clock(0.0))
    feed.start("right")
    rows = ramp_poses(1.0)
    rows[:, col.ARRIVAL] = rows[:, col.T] + 1.0
    feed.push_rows(rows)
    assert feed.offset_s == pytest.approx(101.0)
    again = ramp_poses(0.5)  # the session clock starts at 0 again
    again[:, col.ARRIVAL] = again[:, col.T] + 50.0
    assert feed.push_rows(again) == len(again)
    assert feed.offset_s == pytest.approx(150.0)
    feed.set_side("right")
    assert len(fake_outlet.instances) == 1
    feed.set_side("left")
    assert len(fake_outlet.instances) == 2 and fake_outlet.instances[0].closed
    assert fake_outlet.instances[1].kw["side"] == "left" and feed.side == "left"
    feed.stop()
    assert not feed.running and fake_outlet.instances[1].closed
