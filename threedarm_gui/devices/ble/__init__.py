"""Bluetooth LE sensors: drivers (Pandlet profile, Thingy:52, Movella DOT, WitMotion),
connection manager with reconnect and clock alignment, discovery and headless recording.

Only ``link.bleak_client_factory`` and ``BleDiscovery.discover`` import bleak, so decoders,
clock alignment and the connection logic work (and are tested) without a radio.
"""

from __future__ import annotations

from threedarm_gui.devices.ble.clock_alignment import ClockAligner, SessionClock
from threedarm_gui.devices.ble.discovery import (
    Advertisement,
    BleDiscovery,
    BleUnavailableError,
    match_driver,
)
from threedarm_gui.devices.ble.drivers import DRIVER_NAMES, Driver, make_driver
from threedarm_gui.devices.ble.source import BleSource, ServiceMissingError

__all__ = [
    "DRIVER_NAMES",
    "Advertisement",
    "BleDiscovery",
    "BleSource",
    "BleUnavailableError",
    "ClockAligner",
    "Driver",
    "ServiceMissingError",
    "SessionClock",
    "make_driver",
    "match_driver",
]
