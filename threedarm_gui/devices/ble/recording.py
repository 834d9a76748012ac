"""Headless recording from several BLE sources at once (used by ``threedarm record``).

All sources connect (serialised by the connect lock), start, stream for ``duration_s``
and stop. A source that fails mid-way is reported in its status while the others keep
recording; the recording ends early only when every source has failed.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping

from threedarm_gui.devices.base import DeviceState, DeviceStatus, SampleSink
from threedarm_gui.devices.ble.source import BleSource

StatusCallback = Callable[[dict[str, DeviceStatus]], None]


async def record(
    sources: Mapping[str, BleSource],
    duration_s: float,
    sink: SampleSink,
    on_status: StatusCallback | None = None,
    status_period_s: float = 1.0,
) -> dict[str, DeviceStatus]:
    """Stream every source into ``sink`` for ``duration_s``; final status per sensor.

    Raises ``ConnectionError`` if a source cannot be connected at the start (after
    disconnecting the others).
    """
    try:
        await asyncio.gather(*(s.connect() for s in sources.values()))
        for s in sources.values():
            await s.start(sink)
        t_end = time.monotonic() + duration_s
        while (left := t_end - time.monotonic()) > 0:
            await asyncio.sleep(min(status_period_s, left))
            statuses = {k: s.status() for k, s in sources.items()}
            if on_status is not None:
                on_status(statuses)
            if all(st.state == DeviceState.FAILED for st in statuses.values()):
                break
    finally:
        for s in sources.values():
            with contextlib.suppress(Exception):
                await s.disconnect()
    return {k: s.status() for k, s in sources.items()}
