"""A live session: connected sources → (recorder, display queue) → fusion worker → rings.

The sink the sources call on the event-loop thread does two cheap things: hand the sample
to the recorder (every sample, while recording) and put it into the bounded display queue
the worker drains. Nothing here blocks or waits on the worker.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Signal

from threedarm_gui.core.imu_calibration import ImuCalibration
from threedarm_gui.core.samples import ImuSample
from threedarm_gui.devices.base import DeviceState, SampleSource
from threedarm_gui.storage.recorder import Recorder, RecordingMeta
from threedarm_gui.tracking.sample_queue import SampleQueue, Tracker
from threedarm_gui.ui.fusion_worker import FusionWorker

log = logging.getLogger(__name__)


class LiveSession(QObject):
    """Owns the sources of one connection, the worker and the recorder."""

    error = Signal(str)
    state_changed = Signal(str)  # "connecting" | "streaming" | "disconnected"

    def __init__(
        self,
        tracker_factory: Callable[[], Tracker],
        *,
        queue_maxlen: int = 2000,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self.queue = SampleQueue(queue_maxlen)
        self.worker = FusionWorker(self.queue, tracker_factory)
        self.worker.error.connect(self.error)
        self.recorder = Recorder()
        self.sources: dict[str, SampleSource] = {}
        self.produced: dict[str, int] = {}
        self._listeners: list[Callable[[ImuSample], None]] = []
        #: Sensor → IMU calibration; samples are corrected after the recorder (which keeps
        #: them raw) and before the tracker and the wizard see them.
        self.imu_calibration: dict[str, ImuCalibration] = {}
        #: Called before sources connect (e.g. a calibration chosen meanwhile takes effect).
        self.before_connect: Callable[[], None] | None = None

    # -- plumbing --------------------------------------------------------------------------
    def sink(self, sample: ImuSample) -> None:
        """Called by the sources on the loop thread for every sample."""
        self.produced[sample.sensor] = self.produced.get(sample.sensor, 0) + 1
        if self.recorder.recording:
            self.recorder.write(sample)
        cal = self.imu_calibration.get(sample.sensor)
        if cal is not None:
            sample = cal.apply_sample(sample)
        self.queue.put(sample)
        for f in tuple(self._listeners):  # a listener may remove itself (a wizard closing)
            f(sample)

    def add_listener(self, f: Callable[[ImuSample], None]) -> None:
        """Also call ``f`` for every sample (e.g. the calibration wizard); must not block."""
        self._listeners.append(f)

    def remove_listener(self, f: Callable[[ImuSample], None]) -> None:
        if f in self._listeners:
            self._listeners.remove(f)

    def set_tracker_factory(self, factory: Callable[[], Tracker]) -> None:
        """Use a new tracker from now on (new lengths, filter or calibration)."""
        self.worker.request_reset(factory)

    def update_calibration(self, calibration: Any, factory: Callable[[], Tracker]) -> None:
        """A better calibration for the same sensors and mounting: the running tracker takes
        it without restarting (no new still pose); ``factory`` serves later restarts."""
        self.worker.request_recalibration(calibration, factory)

    @property
    def connected(self) -> bool:
        return bool(self.sources)

    # -- life cycle ------------------------------------------------------------------------
    async def connect_sources(self, sources: dict[str, SampleSource]) -> None:
        """Connect and start ``sources`` (sensor → source); raises ``ConnectionError``."""
        if self.sources:
            await self.disconnect_sources()
        if self.before_connect is not None:
            self.before_connect()
        self.state_changed.emit("connecting")
        self.queue.clear()
        self.produced = {}
        if not self.worker.isRunning():
            self.worker.start()
        else:
            self.worker.request_reset()
        try:
            # One at a time: concurrent connects fail on some Bluetooth stacks.
            for src in sources.values():
                await src.connect()
            self.sources = dict(sources)
            for src in sources.values():
                await src.start(self.sink)
        except Exception:
            await self._close(sources)
            self.sources = {}
            self.state_changed.emit("disconnected")
            raise
        self.state_changed.emit("streaming")

    async def disconnect_sources(self) -> None:
        sources, self.sources = self.sources, {}
        await self._close(sources)
        self.state_changed.emit("disconnected")

    async def _close(self, sources: dict[str, SampleSource]) -> None:
        for src in sources.values():
            try:
                await src.stop()
                await src.disconnect()
            except Exception as exc:  # closing must go on for the other sources
                log.warning("closing %s failed: %s", src.info.name, exc)

    def start_recording(self, folder: Path, meta: RecordingMeta) -> Path:
        meta.devices = [
            {"sensor": k, "id": s.info.id, "name": s.info.name, "driver": s.info.driver}
            for k, s in self.sources.items()
        ]
        if self.imu_calibration:
            meta.imu_calibration = {k: c.to_json() for k, c in self.imu_calibration.items()}
        return self.recorder.start(folder, meta, tuple(self.sources) or ("upper", "lower"))

    def stop_recording(self) -> Path | None:
        return self.recorder.stop()

    def any_lost(self) -> bool:
        return any(s.status().state == DeviceState.LOST for s in self.sources.values())

    async def shutdown(self) -> None:
        """Stop recording, close sources, stop the worker thread."""
        self.stop_recording()
        await self.disconnect_sources()
        self.worker.request_stop()
        # It checks for stop between small batches, so this is quick, except while numba
        # compiles the kernel (first run after an install): then it waits for the compile,
        # since a QThread destroyed while running aborts the process.
        waited = 0.0
        while not self.worker.wait(50):
            await asyncio.sleep(0)
            waited += 0.05
            if waited > 120.0:
                log.error("the fusion worker did not stop within 120 s")
                break
