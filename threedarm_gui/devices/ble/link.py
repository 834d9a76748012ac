"""What the connection manager needs of a BLE client (bleak's ``BleakClient`` or a fake).

Keeping this small protocol lets the same connection code run against bleak's real
backends and against the test suite's ``FakeBleakClient``.
"""

from __future__ import annotations

import asyncio
import weakref
from collections.abc import Callable
from typing import Any, Protocol

NotifyCallback = Callable[[Any, bytearray], None]
DisconnectedCallback = Callable[[Any], None]


class BleClient(Protocol):
    """The subset of ``bleak.BleakClient`` used here."""

    @property
    def is_connected(self) -> bool: ...

    @property
    def services(self) -> Any: ...

    async def connect(self, **kwargs: Any) -> Any: ...

    async def disconnect(self) -> Any: ...

    async def start_notify(
        self, char_specifier: Any, callback: NotifyCallback, **kwargs: Any
    ) -> None: ...

    async def stop_notify(self, char_specifier: Any) -> None: ...

    async def write_gatt_char(
        self, char_specifier: Any, data: bytes, response: bool | None = None
    ) -> None: ...


#: Builds a client for an address (or OS identifier) with a disconnect callback.
ClientFactory = Callable[[str, DisconnectedCallback, float], BleClient]


def bleak_client_factory(
    address: str, on_disconnect: DisconnectedCallback, timeout_s: float
) -> BleClient:
    """A real ``BleakClient`` (imported here so the rest works without bleak installed)."""
    from bleak import BleakClient

    client: BleClient = BleakClient(address, disconnected_callback=on_disconnect, timeout=timeout_s)
    return client


def is_in_progress(exc: BaseException) -> bool:
    """BlueZ's "operation already in progress" (concurrent connects on one adapter)."""
    name = str(getattr(exc, "dbus_error", "") or "")
    return (
        name.endswith("InProgress") or "InProgress" in str(exc) or "in progress" in str(exc).lower()
    )


def unavailable_reason(exc: BaseException) -> str | None:
    """A one-line reason when ``exc`` means "no usable Bluetooth here", else None."""
    dbus_error = str(getattr(exc, "dbus_error", "") or "")
    if dbus_error.endswith(("ServiceUnknown", "NameHasNoOwner")):
        return "the Bluetooth service (BlueZ bluetoothd) is not running"
    if dbus_error.endswith("NotReady"):
        return "the Bluetooth adapter is switched off"
    if isinstance(exc, FileNotFoundError | ConnectionRefusedError):
        return "no system D-Bus to reach the Bluetooth service (BlueZ)"
    if type(exc).__name__ == "BleakBluetoothNotAvailableError":
        return str(exc).strip().rstrip(".") or "no Bluetooth adapter"
    if "adapter" in str(exc).lower() and "no " in str(exc).lower():
        return str(exc).strip().rstrip(".")
    return None


_locks: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, asyncio.Lock] = (
    weakref.WeakKeyDictionary()
)


def connect_lock() -> asyncio.Lock:
    """One lock per event loop: connects to all devices go through it one at a time."""
    loop = asyncio.get_running_loop()
    lock = _locks.get(loop)
    if lock is None:
        lock = _locks[loop] = asyncio.Lock()
    return lock
