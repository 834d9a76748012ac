"""The fusion worker: a QThread that drains the sample queue and runs the tracker.

Sources push ``ImuSample`` s into a bounded ``SampleQueue`` on the event-loop thread (never
blocking; when the worker falls behind the oldest samples are dropped and counted — the
recorder is fed separately and never drops). The worker runs ``ArmTracker.push`` (the same
pipeline as ``threedarm process``) and appends poses and raw samples to ring buffers that
the UI pulls from on its own repaint timer. The UI never waits on the worker; the worker's
exceptions become the ``error`` signal.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from PySide6.QtCore import QThread, Signal

from threedarm_gui.core.samples import ImuSample
from threedarm_gui.ui.ring_buffer import RingBuffer

log = logging.getLogger(__name__)

#: Pose ring columns: t, elbow xyz, wrist xyz (m, GB), q_upper wxyz, q_lower wxyz,
#: elbow flexion (deg), shoulder elevation (deg), wall-clock arrival time of the sample (s).
POSE_COLUMNS: tuple[str, ...] = (
    "t", "elbow_x", "elbow_y", "elbow_z", "wrist_x", "wrist_y", "wrist_z",
    "qu_w", "qu_x", "qu_y", "qu_z", "ql_w", "ql_x", "ql_y", "ql_z",
    "elbow_flexion_deg", "shoulder_elevation_deg", "arrival_s",
)  # fmt: skip
#: Raw ring columns per sensor: t, acc xyz (m/s²), gyr xyz (rad/s), mag xyz (µT).
RAW_COLUMNS: tuple[str, ...] = ("t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz")


class Tracker(Protocol):
    """What the worker needs of ``threedarm_gui.core.pipeline.ArmTracker``."""

    def push(self, sample: ImuSample) -> list[Any]: ...

    @property
    def phase(self) -> str: ...

    @property
    def calibration(self) -> Any: ...


class SampleQueue:
    """Bounded FIFO of (sample, wall-clock arrival s); drops the oldest when full."""

    def __init__(self, maxlen: int = 2000, clock: Callable[[], float] = time.perf_counter):
        self._q: deque[tuple[ImuSample, float]] = deque(maxlen=maxlen)
        self._clock = clock
        self.dropped = 0
        self.put_count = 0

    def put(self, sample: ImuSample) -> None:
        if len(self._q) == self._q.maxlen:
            self.dropped += 1
        self._q.append((sample, self._clock()))
        self.put_count += 1

    def drain(self, limit: int = 10_000) -> list[tuple[ImuSample, float]]:
        out: list[tuple[ImuSample, float]] = []
        q = self._q
        while q and len(out) < limit:
            out.append(q.popleft())  # deque.popleft is atomic: safe against put on another thread
        return out

    def __len__(self) -> int:
        return len(self._q)

    def clear(self) -> None:
        self._q.clear()


class FusionWorker(QThread):
    """Drains ``queue`` into ``tracker_factory()`` and fills ``poses`` and ``raw`` rings."""

    error = Signal(str)  # tracking stopped: shown in a message box
    notice = Signal(str)  # tracking restarted after bad input: shown in the status bar
    phase_changed = Signal(str)
    # The tracker's BodyCalibration once it has one, with the generation of the tracker
    # (see ``generation``): a queued signal of a replaced tracker can arrive late.
    calibrated = Signal(object, int)

    def __init__(
        self,
        queue: SampleQueue,
        tracker_factory: Callable[[], Tracker],
        *,
        pose_capacity: int = 6000,
        raw_capacity: int = 6000,
        sensors: tuple[str, ...] = ("upper", "lower"),
        poll_s: float = 0.004,
    ) -> None:
        super().__init__()
        self.setObjectName("FusionWorker")
        self.queue = queue
        self._factory = tracker_factory
        self._tracker: Tracker | None = None
        self._pending_calibration: Any = None
        self.poses = RingBuffer(pose_capacity, len(POSE_COLUMNS))
        self.raw = {s: RingBuffer(raw_capacity, len(RAW_COLUMNS)) for s in sensors}
        self._poll_s = poll_s
        self._stop = threading.Event()
        self._reset = threading.Event()
        self._phase = ""
        self._calibration_sent = False
        self._generation = 0  # bumped by request_reset (GUI thread)
        self._tracker_generation = 0  # the generation the running tracker was built for
        self.processed = 0
        self.failed = False

    @property
    def tracker(self) -> Tracker | None:
        return self._tracker

    @property
    def phase(self) -> str:
        return self._phase

    def request_recalibration(self, calibration: Any) -> None:
        """Hand the running tracker a new calibration (e.g. a refined heading), keeping its
        state; applied by the worker thread between batches."""
        self._pending_calibration = calibration

    @property
    def generation(self) -> int:
        """How many resets were requested: a ``calibrated`` signal carrying an older number
        comes from a tracker that was already replaced when it arrived."""
        return self._generation

    def request_reset(self) -> None:
        """Start over with a new tracker (new connection, new calibration)."""
        self._generation += 1
        self._reset.set()

    def request_stop(self) -> None:
        self._stop.set()

    def run(self) -> None:  # the thread body
        try:
            self._tracker_generation = self._generation
            self._tracker = self._factory()
            while not self._stop.is_set():
                if self._reset.is_set():
                    self._start_over()
                pending, self._pending_calibration = self._pending_calibration, None
                if pending is not None and hasattr(self._tracker, "update_calibration"):
                    self._tracker.update_calibration(pending)
                batch = self.queue.drain(256)  # small batches: stop and reset stay responsive
                if not batch:
                    time.sleep(self._poll_s)
                    continue
                try:
                    self._process(batch)
                except ValueError as exc:
                    # Bad input the user can fix (e.g. moved during the still pose): say so
                    # and start over with a new tracker, which waits for a new still pose.
                    log.warning("tracking restarted: %s", exc)
                    self.notice.emit(f"Tracking restarted: {exc}")
                    self._start_over()
        except Exception as exc:  # shown to the user by the main window, and logged
            log.exception("fusion worker failed")
            self.failed = True
            self.error.emit(f"Tracking stopped: {type(exc).__name__}: {exc}")

    def _start_over(self) -> None:
        self._reset.clear()
        # After clear, before the factory: request_reset sets the factory, then bumps the
        # generation, then the flag, so the number read here never belongs to a newer
        # factory than the one called (and a reset arriving now leaves the flag set).
        self._tracker_generation = self._generation
        self._tracker = self._factory()
        self._phase = ""
        self._calibration_sent = False
        self.poses.clear()
        for r in self.raw.values():
            r.clear()

    def _process(self, batch: list[tuple[ImuSample, float]]) -> None:
        tracker = self._tracker
        assert tracker is not None
        rows: list[list[float]] = []
        raw_rows: dict[str, list[list[float]]] = {k: [] for k in self.raw}
        for sample, arrival in batch:
            if sample.sensor in raw_rows:
                raw_rows[sample.sensor].append([sample.t, *sample.acc, *sample.gyr, *sample.mag])
            for p in tracker.push(sample):
                rows.append(
                    [
                        p.t, *p.elbow, *p.wrist, *p.q_upper, *p.q_lower,
                        p.elbow_flexion_deg, p.shoulder_elevation_deg, arrival,
                    ]
                )  # fmt: skip
        for k, rr in raw_rows.items():
            if rr:
                self.raw[k].extend(np.asarray(rr, dtype=np.float64))
        if rows:
            self.poses.extend(np.asarray(rows, dtype=np.float64))
        self.processed += len(batch)
        phase = tracker.phase
        if phase != self._phase:
            self._phase = phase
            self.phase_changed.emit(phase)
        if not self._calibration_sent and tracker.calibration is not None:
            self._calibration_sent = True
            self.calibrated.emit(tracker.calibration, self._tracker_generation)
