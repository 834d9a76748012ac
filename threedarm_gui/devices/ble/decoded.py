"""What every BLE decoder returns: one raw sample in session units, before clock alignment.

Decoders are pure functions ``bytes -> list[DecodedSample]`` (a notification may carry
several samples). They raise ``MalformedPacket`` on anything they cannot decode; the
connection manager counts those in ``DeviceStatus.malformed`` and carries on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

#: Standard gravity, m/s² per g.
G0 = 9.80665
DEG = math.pi / 180.0


class MalformedPacket(ValueError):
    """A notification that does not match the driver's packet layout."""


@dataclass(frozen=True, slots=True)
class DecodedSample:
    """One sample in the sensor's own right-handed axes and session units.

    ``acc`` m/s² (specific force, +9.81 on the axis pointing up at rest); ``gyr`` rad/s;
    ``mag`` µT, or None when this packet carries no magnetometer reading (the source then
    repeats the last one it had); ``device_time_s`` the device's own clock in s when the
    packet has one (unwrapped by the clock aligner); ``counter`` a raw sample counter
    when the packet has one (wraps at the driver's counter modulus).
    """

    acc: Vec3
    gyr: Vec3
    mag: Vec3 | None = None
    device_time_s: float | None = None
    counter: int | None = None


def scaled(values: tuple[float, ...] | list[float], scale: float) -> Vec3:
    """First three values times ``scale``."""
    return (values[0] * scale, values[1] * scale, values[2] * scale)
