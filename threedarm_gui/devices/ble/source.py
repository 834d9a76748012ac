"""``BleSource``: one BLE sensor behind the app's ``SampleSource`` interface.

Per device: the notification callback only stamps ``time.monotonic()`` and enqueues the
bytes; a consumer task decodes, aligns clocks and feeds the sink; a supervisor task
reconnects after a link loss with exponential backoff (capped) until
``reconnect_limit_s``, re-enabling notifications and the start writes each time. The gap
is recorded in ``DeviceStatus.gaps`` and the first sample after it carries ``gap = 1``.
Connects (first and re-) go through one lock per event loop, because BlueZ refuses
concurrent connects with "InProgress"; an InProgress answer is retried with backoff.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections import deque
from dataclasses import replace

from threedarm_gui.core.samples import ImuSample
from threedarm_gui.devices.base import (
    DeviceInfo,
    DeviceState,
    DeviceStatus,
    SampleSink,
    SampleSource,
)
from threedarm_gui.devices.ble.clock_alignment import AlignedTime, ClockAligner, SessionClock
from threedarm_gui.devices.ble.decoded import DecodedSample, MalformedPacket, Vec3
from threedarm_gui.devices.ble.drivers import NAN3, Driver, GattWrite
from threedarm_gui.devices.ble.link import (
    BleClient,
    ClientFactory,
    bleak_client_factory,
    connect_lock,
    is_in_progress,
    unavailable_reason,
)

log = logging.getLogger(__name__)


class ServiceMissingError(ConnectionError):
    """The device does not offer the driver's service (wrong driver or profile)."""


class BleSource(SampleSource):
    """One sensor on one BLE link. Times in s; see the module docstring for the tasks."""

    def __init__(
        self,
        info: DeviceInfo,
        sensor: str,
        driver: Driver,
        clock: SessionClock | None = None,
        client_factory: ClientFactory | None = None,
        *,
        connect_timeout_s: float = 10.0,
        connect_attempts: int = 4,
        reconnect_limit_s: float = 30.0,
        backoff_initial_s: float = 0.2,
        backoff_max_s: float = 4.0,
        queue_size: int = 20000,
    ) -> None:
        self.info = info
        self.sensor = sensor
        self.driver = driver
        self.clock = clock if clock is not None else SessionClock()
        self._factory = client_factory or bleak_client_factory
        self.connect_timeout_s = connect_timeout_s
        self.connect_attempts = connect_attempts
        self.reconnect_limit_s = reconnect_limit_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.aligner: ClockAligner[DecodedSample] = ClockAligner(
            1.0 / driver.rate_hz,
            counter_modulus=driver.counter_modulus,
            device_time_wrap_s=driver.device_time_wrap_s,
        )
        self._status = DeviceStatus(rssi=info.rssi)
        self._client: BleClient | None = None
        self._queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue(maxsize=queue_size)
        self._sink: SampleSink | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._poll_task: asyncio.Task[None] | None = None
        self._link_lost = asyncio.Event()
        self._closing = False
        self._streaming = False
        self._gap_pending = False
        self._gap_start: float | None = None
        self._arrivals: deque[float] = deque()
        self._last_mag: Vec3 = NAN3
        self.attempts = 0  # connect calls made (for tests and the UI)
        self.reconnects = 0

    # -- SampleSource -------------------------------------------------------------------

    async def connect(self) -> None:
        self._closing = False
        self._set(DeviceState.CONNECTING, f"connecting to {self.info.name}")
        try:
            await self._open_link(self.connect_attempts)
        except ConnectionError as exc:
            self._set(DeviceState.FAILED, str(exc))
            raise
        self._set(DeviceState.CONNECTED, "connected")

    async def start(self, sink: SampleSink) -> None:
        if self._client is None or not self._client.is_connected:
            await self.connect()
        self._sink = sink
        self._streaming = True
        await self._enable_stream()
        self._tasks = [
            asyncio.create_task(self._consume(), name=f"ble-consume-{self.sensor}"),
            asyncio.create_task(self._supervise(), name=f"ble-supervise-{self.sensor}"),
        ]
        self._set(DeviceState.STREAMING, "streaming")

    async def stop(self) -> None:
        self._streaming = False
        await self._cancel_poll()
        for task in self._tasks:
            if task.get_name().startswith("ble-supervise"):
                task.cancel()
        client = self._client
        if client is not None and client.is_connected:
            # The link may drop while we stop; a failed stop write changes nothing then.
            with contextlib.suppress(Exception):
                await client.stop_notify(self.driver.notify_char)
            for w in self.driver.stop_writes():
                with contextlib.suppress(Exception):
                    await client.write_gatt_char(w.char, w.data, response=w.response)
        await self._drain()
        self._emit(self.aligner.release_held())  # nothing that arrived stays held
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        if self._status.state not in (DeviceState.FAILED,):
            self._set(
                DeviceState.CONNECTED if self._connected() else DeviceState.DISCONNECTED, "stopped"
            )

    async def disconnect(self) -> None:
        self._closing = True
        if self._streaming or self._tasks:
            await self.stop()
        client, self._client = self._client, None
        if client is not None:
            with contextlib.suppress(Exception):
                await client.disconnect()
        if self._status.state != DeviceState.FAILED:
            self._set(DeviceState.DISCONNECTED, "disconnected")

    def status(self) -> DeviceStatus:
        now = time.monotonic()
        while self._arrivals and now - self._arrivals[0] > 2.0:
            self._arrivals.popleft()
        self._status.rate_hz = len(self._arrivals) / 2.0
        self._status.lost = self.aligner.lost + self._overflow
        self._status.duplicates = self.aligner.duplicates
        return replace(self._status, gaps=list(self._status.gaps))

    _overflow = 0

    # -- link ---------------------------------------------------------------------------

    def _connected(self) -> bool:
        return self._client is not None and bool(self._client.is_connected)

    def _set(self, state: DeviceState, message: str) -> None:
        self._status.state = state
        self._status.message = message

    def _on_disconnected(self, _client: object) -> None:
        if self._closing or not self._streaming:
            return
        if self._gap_start is None:
            self._gap_start = self.clock.now()
        self._set(DeviceState.LOST, "link lost")
        self._link_lost.set()

    async def _open_link(self, attempts: int) -> None:
        """Connect under the lock, check the service; retries InProgress and transient errors."""
        if self._client is None:
            self._client = self._factory(
                self.info.id, self._on_disconnected, self.connect_timeout_s
            )
        client = self._client
        delay = self.backoff_initial_s
        last: BaseException | None = None
        for attempt in range(attempts):
            self.attempts += 1
            try:
                async with connect_lock():
                    await asyncio.wait_for(client.connect(), self.connect_timeout_s)
                break
            except TimeoutError:
                last = ConnectionError(
                    f"{self.info.name} ({self.info.id}) did not answer within "
                    f"{self.connect_timeout_s:g} s"
                )
                with contextlib.suppress(Exception):
                    await client.disconnect()
            except Exception as exc:  # bleak raises BleakError/BleakDBusError/OSError
                last = exc
                if not is_in_progress(exc):
                    log.info("connect to %s failed: %s", self.info.id, exc)
            if attempt + 1 < attempts:
                await asyncio.sleep(delay)
                delay = min(delay * 2, self.backoff_max_s)
        else:
            why = unavailable_reason(last) if last is not None else None
            reason = (
                last
                if isinstance(last, ConnectionError) and not why
                else ConnectionError(
                    f"cannot connect to {self.info.name} ({self.info.id}): "
                    + (f"Bluetooth is not available: {why}" if why else str(last))
                )
            )
            raise reason
        self._check_service(client)

    def _check_service(self, client: BleClient) -> None:
        services = client.services
        if services is not None and services.get_service(self.driver.service) is not None:
            return
        offered = sorted(str(s.uuid) for s in services) if services is not None else []
        raise ServiceMissingError(
            f"{self.info.name} ({self.info.id}) does not offer the {self.driver.name} service "
            f"{self.driver.service} (offered: {', '.join(offered) or 'none'}); "
            "wrong --driver, or the device profile does not match this device"
        )

    async def _enable_stream(self) -> None:
        client = self._client
        assert client is not None
        for w in self.driver.start_writes():
            await client.write_gatt_char(w.char, w.data, response=w.response)
        await client.start_notify(self.driver.notify_char, self._on_notify)
        poll = self.driver.poll()
        if poll is not None:
            await self._cancel_poll()
            self._poll_task = asyncio.create_task(self._poll(*poll), name=f"ble-poll-{self.sensor}")

    async def _cancel_poll(self) -> None:
        task, self._poll_task = self._poll_task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def _poll(self, period_s: float, write: GattWrite) -> None:
        while True:
            client = self._client
            if client is not None and client.is_connected:
                try:
                    await client.write_gatt_char(write.char, write.data, response=write.response)
                except Exception as exc:  # link loss is handled by the supervisor
                    log.debug("poll write to %s failed: %s", self.info.id, exc)
            await asyncio.sleep(period_s)

    def _on_notify(self, _sender: object, data: bytearray) -> None:
        # Runs in bleak's callback: stamp and enqueue only.
        try:
            self._queue.put_nowait((time.monotonic(), bytes(data)))
        except asyncio.QueueFull:
            self._overflow += 1

    async def _supervise(self) -> None:
        while self._streaming:
            await self._link_lost.wait()
            self._link_lost.clear()
            if not self._streaming or self._closing:
                return
            await self._reconnect()

    async def _reconnect(self) -> None:
        await self._cancel_poll()
        gap_start = self._gap_start if self._gap_start is not None else self.clock.now()
        deadline = time.monotonic() + self.reconnect_limit_s
        delay = self.backoff_initial_s
        while self._streaming and not self._closing:
            self._set(DeviceState.RECONNECTING, f"reconnecting (next try in ≤ {delay:.1f} s)")
            try:
                await self._open_link(1)
                await self._enable_stream()
            except ServiceMissingError as exc:
                self._fail(gap_start, str(exc))
                return
            except Exception as exc:  # any failure of one attempt: back off and retry
                self._status.message = f"reconnect failed: {exc}"
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    self._fail(
                        gap_start,
                        f"{self.info.name} did not come back within {self.reconnect_limit_s:g} s",
                    )
                    return
                await asyncio.sleep(min(delay, remaining))
                delay = min(delay * 2, self.backoff_max_s)
                continue
            self._status.gaps.append((gap_start, self.clock.now()))
            self._gap_start = None
            self._emit(self.aligner.release_held())  # the previous segment's, unmarked
            self._gap_pending = True
            self.aligner.new_segment()
            self.reconnects += 1
            self._set(DeviceState.STREAMING, f"streaming (reconnected {self.reconnects}×)")
            return

    def _fail(self, gap_start: float, message: str) -> None:
        self._status.gaps.append((gap_start, self.clock.now()))
        self._gap_start = None
        self._set(DeviceState.FAILED, message)
        log.warning("%s (%s): %s", self.sensor, self.info.id, message)

    # -- decoding -----------------------------------------------------------------------

    async def _drain(self) -> None:
        """Wait (briefly) until everything already received has been decoded."""
        for _ in range(200):
            if self._queue.empty():
                return
            await asyncio.sleep(0.005)

    async def _consume(self) -> None:
        while True:
            arrival, data = await self._queue.get()
            self._handle(arrival, data)

    def _handle(self, arrival_monotonic: float, data: bytes) -> None:
        self._arrivals.append(arrival_monotonic)
        try:
            decoded = self.driver.decode(data)
        except MalformedPacket as exc:
            self._status.malformed += 1
            log.debug("%s: malformed packet: %s", self.sensor, exc)
            return
        arrival = self.clock.from_monotonic(arrival_monotonic)
        for d in decoded:
            self._emit(self.aligner.feed(arrival, d.device_time_s, d.counter, d))

    def _emit(self, ready: list[tuple[AlignedTime, DecodedSample | None]]) -> None:
        for aligned, d in ready:
            assert d is not None
            self._status.received += 1
            mag = d.mag if d.mag is not None else self._last_mag
            if d.mag is not None and not math.isnan(d.mag[0]):
                self._last_mag = d.mag
            extra = {"seq": float(aligned.seq), "gap": 1.0 if self._gap_pending else 0.0}
            self._gap_pending = False
            if self._sink is not None:
                self._sink(ImuSample(aligned.t, self.sensor, d.acc, d.gyr, mag, extra))
