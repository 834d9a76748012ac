"""Live poses to an LSL outlet (Qt-free): the app's "Stream to LSL" toggle.

``LslFeed`` is handed each batch of new pose rows (``pose_layout.LIVE_POSE_COLUMNS``) by the
thread that produced them (the app's fusion worker, right after the tracker step), and
pushes them to a ``exports.lsl_outlet.MoCapOutlet``, which it creates only when started (an
outlet opens network sockets) and closes when stopped. ``start``/``stop``/``set_side`` come
from another thread (the GUI): a lock keeps the outlet consistent.

Timestamps: a live pose carries its session time ``t`` and the wall time its newest input
sample reached the app (``arrival_s``, ``time.perf_counter``). The session clock's offset to
the LSL clock is the smallest ``lsl(arrival) − t`` seen so far: the least delayed sample
bounds it best, and poses are stamped ``t + offset``, on the sample clock. The delivery
delay before arrival is not known here (``compensated_lag`` declares the nominal tracker
latency).

Latency (``latencies_s``): for each live pose, the LSL-clock time the outlet had it
(``push_sample`` returned) minus the LSL-clock time the later of its two sensor samples (the
upper sample and the forearm sample it waited for) arrived in the app, which is the arrival
the pose row carries. Poses of the still pose, held by the tracker until the calibration is
known and then released at once, are pushed but not counted (``held``).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import pose_layout as col
from threedarm_gui.core.pipeline import ArmPose

Array = NDArray[np.float64]

#: Nominal sample rate of the live tracker (Hz), declared in the stream.
RATE_HZ = 100.0
#: A pose waits for the next forearm sample; declared as the compensated lag (s).
COMPENSATED_LAG_S = 1.0 / RATE_HZ
#: How many push records are kept: 5 min at 100 Hz.
RECORDS_KEPT = 30_000


def poses_from_rows(rows: Array) -> list[ArmPose]:
    """Pose rows (n, ≥ ``col.N_POSE``) as ``ArmPose`` objects (what the outlet takes)."""
    return [
        ArmPose(
            t=float(r[col.T]),
            elbow=r[col.ELBOW].copy(),
            wrist=r[col.WRIST].copy(),
            q_upper=r[col.Q_UPPER].copy(),
            q_lower=r[col.Q_LOWER].copy(),
            elbow_flexion_deg=float(r[col.ELBOW_FLEXION]),
            shoulder_elevation_deg=float(r[col.SHOULDER_ELEVATION]),
        )
        for r in rows
    ]


def clock_offset(clock: Callable[[], float], wall: Callable[[], float], tries: int = 50) -> float:
    """``clock() − wall()`` (s) from the tightest of ``tries`` ``wall`` reads bracketing a
    ``clock`` read: one unbracketed pair is off by however long the thread was preempted
    between the two reads (tens of ms on a loaded machine), and every later stamp with it.
    Both are monotonic clocks of the same rate (the host's), so once per outlet is enough."""
    best = (math.inf, 0.0)
    for _ in range(tries):
        a = wall()
        c = clock()
        b = wall()
        if b - a < best[0]:
            best = (b - a, c - (a + b) / 2)
    return best[1]


class LslFeed:
    """Pushes live poses to an LSL ``MoCap`` outlet while started.

    ``lsl_clock`` and ``wall_clock`` (s) are ``pylsl.local_clock`` and ``time.perf_counter``
    unless a test gives others.
    """

    def __init__(
        self,
        name: str = "3DArm",
        lsl_clock: Callable[[], float] | None = None,
        wall_clock: Callable[[], float] | None = None,
    ) -> None:
        import time

        self.name = name
        self.outlet: Any = None
        self.side = "right"
        self._lsl_clock = lsl_clock
        self._wall = wall_clock or time.perf_counter
        self._lock = threading.Lock()
        self.offset_s = math.inf
        self.last_t = -math.inf
        self.lsl_minus_wall_s = 0.0
        #: Sample-to-outlet latency (s) of the live poses pushed (module doc), newest last.
        self.latencies_s: deque[float] = deque(maxlen=RECORDS_KEPT)
        #: (session t, timestamp, arrival, pushed) of each live pose pushed: its session
        #: time and then LSL-clock times (s).
        self.records: deque[tuple[float, float, float, float]] = deque(maxlen=RECORDS_KEPT)
        self.held = 0
        #: LSL timestamps (s) of the held poses pushed (not in ``records``), newest last.
        self.held_stamps: deque[float] = deque(maxlen=RECORDS_KEPT)
        self.pushed = 0

    @property
    def running(self) -> bool:
        return self.outlet is not None

    def start(self, side: str) -> None:
        """Open the outlet (sockets) for the ``side`` arm. Raises ``ImportError`` without
        pylsl."""
        from threedarm_gui.exports.lsl_outlet import MoCapOutlet  # pylsl: only when started

        if self._lsl_clock is None:
            import pylsl

            self._lsl_clock = pylsl.local_clock
        with self._lock:
            self._close()
            self.side = side
            self.offset_s = math.inf
            self.last_t = -math.inf
            self.lsl_minus_wall_s = clock_offset(self._lsl_clock, self._wall)
            self.outlet = MoCapOutlet(
                name=self.name,
                source_id=f"3darm-gui-{side}",
                rate_hz=RATE_HZ,
                side=side,
                compensated_lag_s=COMPENSATED_LAG_S,
                session_to_lsl=lambda t: t + self.offset_s,
            )

    def stop(self) -> None:
        with self._lock:
            self._close()

    def _close(self) -> None:
        if self.outlet is not None:
            self.outlet.close()
        self.outlet = None

    def set_side(self, side: str) -> None:
        """The tracked arm changed: a new outlet (its description names the side)."""
        if self.running and side != self.side:
            self.start(side)

    def push_rows(self, rows: Array, held: NDArray[np.bool_] | None = None) -> int:
        """Push the new pose rows (oldest first) now; ``held[i]`` True: row ``i`` was held
        back by the tracker (still pose), not counted in the latency. Returns how many were
        sent (rows not newer than the last pushed are skipped, and so are rows with a
        non-finite value)."""
        with self._lock:
            if self.outlet is None or not len(rows):
                return 0
            t = rows[:, col.T]
            if t[-1] < self.last_t:  # another connection: its clock starts again
                self.last_t, self.offset_s = -math.inf, math.inf
            new = t > self.last_t
            rows = rows[new]
            if not len(rows):
                return 0
            is_held = np.zeros(len(rows), dtype=bool) if held is None else held[new]
            assert self._lsl_clock is not None
            arrival_lsl = rows[:, col.ARRIVAL] + self.lsl_minus_wall_s
            self.offset_s = min(self.offset_s, float(np.min(arrival_lsl - rows[:, col.T])))
            stamps = rows[:, col.T] + self.offset_s
            # Timed here (``latencies_s``), not by the outlet's own list.
            sent = self.outlet.push(poses_from_rows(rows), live=False)
            pushed_lsl = self._lsl_clock()
            self.last_t = float(rows[-1, col.T])
            n = 0
            for t_s, ts, arr, h, ok in zip(
                rows[:, col.T].tolist(),
                stamps.tolist(),
                arrival_lsl.tolist(),
                is_held.tolist(),
                sent,
                strict=True,
            ):
                if not ok:
                    continue
                n += 1
                if h:
                    self.held += 1
                    self.held_stamps.append(ts)
                else:
                    self.latencies_s.append(pushed_lsl - arr)
                    self.records.append((t_s, ts, arr, pushed_lsl))
            self.pushed += n
            return n
