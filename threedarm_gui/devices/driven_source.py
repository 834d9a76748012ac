"""The life cycle shared by sources that a local driver feeds (the simulated arm, a replayed
file): connect is immediate, start hands the sink over and tells the driver, stop and
disconnect undo it. The driver calls ``_deliver`` per sample and ``_fail`` on an error."""

from __future__ import annotations

from typing import Protocol

from threedarm_gui.core.samples import ImuSample
from threedarm_gui.devices.base import DeviceState, DeviceStatus, SampleSink, SampleSource


class SourceDriver(Protocol):
    """What drives a :class:`DrivenSource`: told when its sources start and stop streaming."""

    def _source_started(self) -> None: ...

    async def _source_stopped(self) -> None: ...


class DrivenSource(SampleSource):
    """A sensor whose samples come from ``driver`` rather than from a link."""

    def __init__(self, driver: SourceDriver, sensor: str, status: DeviceStatus) -> None:
        self._driver = driver
        self.sensor = sensor
        self._status = status
        self._sink: SampleSink | None = None

    @property
    def streaming(self) -> bool:
        return self._sink is not None

    async def connect(self) -> None:
        self._status.state = DeviceState.CONNECTED
        self._status.message = ""

    async def start(self, sink: SampleSink) -> None:
        if self._status.state not in (DeviceState.CONNECTED, DeviceState.STREAMING):
            raise ConnectionError(f"{self.info.name} is not connected")
        self._sink = sink
        self._status.state = DeviceState.STREAMING
        self._driver._source_started()

    async def stop(self) -> None:
        if self._sink is None:
            return
        self._sink = None
        if self._status.state == DeviceState.STREAMING:
            self._status.state = DeviceState.CONNECTED
        await self._driver._source_stopped()

    async def disconnect(self) -> None:
        await self.stop()
        self._status.state = DeviceState.DISCONNECTED

    def _deliver(self, sample: ImuSample) -> None:
        """Count and pass on one sample (dropped while not started)."""
        if self._sink is None:
            return
        self._count(sample)
        self._sink(sample)

    def _count(self, sample: ImuSample) -> None:
        self._status.received += 1

    def _fail(self, message: str) -> None:
        self._sink = None
        self._status.state = DeviceState.FAILED
        self._status.message = message
