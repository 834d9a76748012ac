"""Headless recording from several BLE sources at once (used by ``threedarm record``).

All sources connect (serialised by the connect lock), start, stream for ``duration_s``
and stop. A source that fails mid-way is reported in its status while the others keep
recording; the recording ends early only when every source has failed, or when ``stop``
is set (a signal: the sources are still stopped and disconnected in order).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping
from typing import Any

from threedarm_gui.devices.base import DeviceState, DeviceStatus, SampleSink
from threedarm_gui.devices.ble.source import BleSource

StatusCallback = Callable[[dict[str, DeviceStatus]], None]


async def _until(stop: asyncio.Event | None, timeout_s: float) -> bool:
    """Sleep ``timeout_s`` s or until ``stop`` is set; True when it was set."""
    if stop is None:
        await asyncio.sleep(timeout_s)
        return False
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stop.wait(), timeout_s)
    return stop.is_set()


async def _connect_all(sources: Mapping[str, BleSource], stop: asyncio.Event | None) -> bool:
    """Connect every source; False when ``stop`` was set first (connects cancelled)."""
    connects = asyncio.gather(*(s.connect() for s in sources.values()))
    if stop is None:
        await connects
        return True
    stopper = asyncio.ensure_future(stop.wait())
    pending: set[asyncio.Future[Any]] = {connects, stopper}
    try:
        await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
    finally:
        stopper.cancel()
    if connects.done():
        connects.result()  # raises the first connect error
        return True
    connects.cancel()
    with contextlib.suppress(asyncio.CancelledError, ConnectionError):
        await connects
    return False


async def record(
    sources: Mapping[str, BleSource],
    duration_s: float,
    sink: SampleSink,
    on_status: StatusCallback | None = None,
    status_period_s: float = 1.0,
    stop: asyncio.Event | None = None,
) -> dict[str, DeviceStatus]:
    """Stream every source into ``sink`` for ``duration_s`` (or until ``stop`` is set);
    final status per sensor.

    Raises ``ConnectionError`` if a source cannot be connected at the start (after
    disconnecting the others).
    """
    try:
        if not await _connect_all(sources, stop):
            return {k: s.status() for k, s in sources.items()}
        for s in sources.values():
            await s.start(sink)
        t_end = time.monotonic() + duration_s
        while (left := t_end - time.monotonic()) > 0:
            stopped = await _until(stop, min(status_period_s, left))
            statuses = {k: s.status() for k, s in sources.items()}
            if on_status is not None:
                on_status(statuses)
            if stopped or all(st.state == DeviceState.FAILED for st in statuses.values()):
                break
    finally:
        for s in sources.values():
            with contextlib.suppress(Exception):
                await s.disconnect()
    return {k: s.status() for k, s in sources.items()}
