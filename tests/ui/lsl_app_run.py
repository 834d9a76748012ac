"""The running app streaming to LSL, received by a pylsl inlet in the same process: shared by
``tests/ui/test_lsl_app.py`` (the functional checks) and ``benchmarks/bench_lsl.py`` (the
latency figures).

The app runs its simulated sensors in real time (two sensors, 100 Hz). Once it tracks, a
thread pulls the inlet for ``seconds``; then the sensors are disconnected and what is still
in flight is drained. Measured, for the live poses pushed while the inlet was open:

* **sample-to-outlet latency**: LSL-clock time the outlet had the pose (``push_sample``
  returned) minus the LSL-clock time the later of its two sensor samples arrived in the
  app's sink (``exports.live_lsl_feed``);
* **sample-to-inlet**: the time the inlet thread got it minus the same arrival (an upper
  bound: it adds LSL's transport and the inlet's own polling);
* **repaint**: the first 40 Hz repaint tick that could see the pose in the ring minus the
  arrival: what pushing from the repaint timer (the earlier design) would have added;
* received fraction, order, and each timestamp against the simulated sample's true time on
  the LSL clock (the simulator's session clock, read between two LSL clock reads).
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pylsl

from threedarm_gui.core import pose_layout as col
from threedarm_gui.exports.live_lsl_feed import clock_offset


@dataclass
class LslRun:
    """What one run measured (times in s; arrays per live pose pushed while the inlet was
    open, in push order)."""

    to_outlet_s: np.ndarray
    to_inlet_s: np.ndarray
    repaint_s: np.ndarray
    stamp_error_s: np.ndarray  # timestamp − true sample time (LSL clock)
    received: int
    expected: int
    in_order: float  # fraction of consecutive received timestamps that increase
    lost_matches: int  # received samples whose timestamp matched no pose pushed (held or live)
    meta_xml: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def _true_offset(arm: Any, tries: int = 50) -> float:
    """LSL-clock time minus session time of the simulated arm (time scale 1), from the
    tightest of ``tries`` session-clock reads bracketed by two LSL clock reads."""
    best = (np.inf, 0.0)
    for _ in range(tries):
        a = pylsl.local_clock()
        s = arm.now_s()
        b = pylsl.local_clock()
        if b - a < best[0]:
            best = (b - a, (a + b) / 2 - s)
    return best[1]


class _Puller(threading.Thread):
    """Pulls the inlet until stopped, stamping each chunk with the LSL clock."""

    def __init__(self, inlet: Any) -> None:
        super().__init__(daemon=True)
        self.inlet = inlet
        self.stamps: list[float] = []
        self.got_at: list[float] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while True:
            _, ts = self.inlet.pull_chunk(timeout=0.002)
            now = pylsl.local_clock()
            self.stamps += ts
            self.got_at += [now] * len(ts)
            if self.stop.is_set() and not ts:
                return


async def run_app_stream(window: Any, seconds: float, *, settle_s: float = 1.0) -> LslRun:
    """Connect ``window``'s simulated sensors (time scale 1), stream to LSL, measure."""
    from tests.qt_support import wait_for

    loop = asyncio.get_running_loop()
    w = window.live.worker
    await window.connect_simulated("free")
    arm = window.sim_arm
    assert arm is not None and arm.time_scale == 1.0, "timestamps are checked in real time"
    feed = window.lsl.feed
    feed.name = f"3DArm-app-{os.getpid()}-{time.monotonic_ns()}"
    window.lsl.action.setChecked(True)
    assert feed.running, "the LSL outlet did not start"
    found = await loop.run_in_executor(None, lambda: pylsl.resolve_byprop("name", feed.name, 1, 20))
    assert found, "the app's stream is not visible on the network"
    inlet = pylsl.StreamInlet(found[0], max_buflen=60)
    await loop.run_in_executor(None, lambda: inlet.open_stream(10))
    meta_xml = (await loop.run_in_executor(None, lambda: inlet.info(10))).as_xml()
    await wait_for(lambda: w.phase == "tracking", 60, "the still-pose calibration")
    await asyncio.sleep(settle_s)

    # What the repaint timer would have seen: each pose's first tick (after the window's
    # own slot, in the same tick), for the poses that arrived once the inlet was open.
    seen_total = [w.poses.total]
    repaint: list[float] = []
    lsl_minus_wall = clock_offset(pylsl.local_clock, time.perf_counter)

    def on_tick() -> None:
        total = w.poses.total
        new = min(total - seen_total[0], w.poses.capacity)
        seen_total[0] = total
        if new > 0:
            now_lsl = pylsl.local_clock()
            arrival = w.poses.latest(new)[:, col.ARRIVAL] + lsl_minus_wall
            repaint.extend((now_lsl - arrival[arrival >= t_open]).tolist())

    inlet.flush()  # what came before (the held still pose): not measured
    t_open = pylsl.local_clock()
    window.repaint_timer.timeout.connect(on_tick)
    puller = _Puller(inlet)
    puller.start()
    offsets = [_true_offset(arm)]
    await asyncio.sleep(seconds / 2)
    offsets.append(_true_offset(arm))
    await asyncio.sleep(seconds / 2)
    offsets.append(_true_offset(arm))
    window.repaint_timer.timeout.disconnect(on_tick)
    await window.disconnect_sensors()
    await asyncio.sleep(0.5)
    puller.stop.set()
    await loop.run_in_executor(None, puller.join)
    window.lsl.action.setChecked(False)

    by_stamp = {round(r[1], 7): r for r in feed.records}
    held_stamps = {round(s, 7) for s in feed.held_stamps}
    records = [r for r in feed.records if r[2] >= t_open]  # arrived once the inlet was open
    stamps = np.asarray(puller.stamps)
    got_at = np.asarray(puller.got_at)
    matched = [by_stamp.get(round(s, 7)) for s in stamps]
    # A held pose (the still pose's, released at once) can still be in flight when the
    # inlet is flushed: received, pushed, not a live pose.
    ok = np.array(
        [m is not None or round(s, 7) in held_stamps for m, s in zip(matched, stamps, strict=True)],
        dtype=bool,
    )
    live = np.array([m is not None and m[2] >= t_open for m in matched], dtype=bool)
    rec = np.array([m for m, keep in zip(matched, live, strict=True) if keep]).reshape(-1, 4)
    expected = len(records)
    offset = float(np.median(offsets))
    return LslRun(
        to_outlet_s=np.array([r[3] - r[2] for r in records]),
        to_inlet_s=got_at[live] - rec[:, 2],
        repaint_s=np.asarray(repaint),
        stamp_error_s=rec[:, 1] - (offset + rec[:, 0]),
        received=int(live.sum()),
        expected=expected,
        in_order=float(np.mean(np.diff(stamps) > 0)) if len(stamps) > 1 else 0.0,
        lost_matches=int((~ok).sum()),
        meta_xml=meta_xml,
        extra={
            # arrival − true sample time: the source's delivery (its tick), before the app
            "delivery_s": np.array([r[2] - (offset + r[0]) for r in records]),
            "true_offset_spread_s": float(np.ptp(offsets)),
            "dropped_by_display_queue": window.live.queue.dropped,
            "held": feed.held,
            "held_received": int(sum(round(s, 7) in held_stamps for s in stamps)),
            "unmatched": _unmatched(stamps[~ok], feed, t_open),
        },
    )


def _unmatched(stamps: np.ndarray, feed: Any, t_open: float) -> list[str]:
    """Each received timestamp no pose pushed had, against the nearest one pushed (why a
    run failed)."""
    pushed = np.sort(np.r_[[r[1] for r in feed.records], list(feed.held_stamps)])
    out = []
    for s in stamps[:10].tolist():
        near = pushed[np.argmin(np.abs(pushed - s))] if len(pushed) else np.nan
        out.append(
            f"{s - t_open:+.4f} s after the flush, nearest pushed {(s - near) * 1e3:+.4f} ms away"
        )
    return out
