"""Driver descriptions: what to subscribe to, what to write, and how to decode, per device kind.

A ``Driver`` instance belongs to one device (decoders may keep state, e.g. WitMotion's last
polled magnetometer reading). ``make_driver(name)`` builds one; ``DRIVER_NAMES`` lists them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from threedarm_gui.devices.ble import movella_dot, thingy52, witmotion
from threedarm_gui.devices.ble.decoded import DecodedSample, Vec3
from threedarm_gui.devices.ble.pandlet_profile import PandletProfile, load_profile

NAN3: Vec3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class GattWrite:
    """One write to a characteristic."""

    char: str
    data: bytes
    response: bool = True


class Driver:
    """Base: subclasses set the UUIDs and implement ``decode``."""

    name: str = ""
    #: Service the device must offer; connecting fails with a clear message otherwise.
    service: str = ""
    #: Characteristic whose notifications carry samples.
    notify_char: str = ""
    #: Samples per second the driver configures (or the device's fixed rate).
    rate_hz: float = 100.0
    #: Advertised service UUIDs and name prefixes that identify the device in a scan.
    advertised_services: tuple[str, ...] = ()
    name_prefixes: tuple[str, ...] = ()
    #: Modulus of ``DecodedSample.counter`` (None: no counter); device clock wrap in s.
    counter_modulus: int | None = None
    device_time_wrap_s: float | None = None

    def start_writes(self) -> list[GattWrite]:
        """Writes that configure and start streaming (sent again after every reconnect)."""
        return []

    def stop_writes(self) -> list[GattWrite]:
        return []

    def poll(self) -> tuple[float, GattWrite] | None:
        """(period s, write) for a value the device only sends on request, else None."""
        return None

    def decode(self, packet: bytes) -> list[DecodedSample]:
        raise NotImplementedError

    def matches(self, name: str | None, service_uuids: Sequence[str]) -> bool:
        """Whether a scanned device looks like one of ours."""
        uuids = {u.lower() for u in service_uuids}
        if any(s in uuids for s in (self.service, *self.advertised_services)):
            return True
        return bool(name) and any(str(name).startswith(p) for p in self.name_prefixes)


class Thingy52Driver(Driver):
    name = "thingy52"
    service = thingy52.MOTION_SERVICE
    notify_char = thingy52.RAW_CHAR
    advertised_services = (thingy52.ADVERTISED_SERVICE,)
    name_prefixes = ("Thingy",)

    def __init__(self, rate_hz: float = 100.0) -> None:
        self.rate_hz = rate_hz

    def start_writes(self) -> list[GattWrite]:
        return [GattWrite(thingy52.CONFIG_CHAR, thingy52.config_packet(round(self.rate_hz)))]

    def decode(self, packet: bytes) -> list[DecodedSample]:
        return thingy52.decode_raw(packet)


class MovellaDotDriver(Driver):
    name = "movella-dot"
    service = movella_dot.MEASUREMENT_SERVICE
    notify_char = movella_dot.DATA_CHAR
    advertised_services = (movella_dot.CONFIG_SERVICE,)
    name_prefixes = ("Xsens DOT", "Movella DOT")
    device_time_wrap_s = movella_dot.TIMESTAMP_WRAP_S

    def __init__(self, rate_hz: float = 60.0) -> None:
        # The DOT streams at 1–60 Hz, set in its configuration; we do not change it.
        self.rate_hz = rate_hz

    def start_writes(self) -> list[GattWrite]:
        return [GattWrite(movella_dot.CONTROL_CHAR, movella_dot.start_command())]

    def stop_writes(self) -> list[GattWrite]:
        return [GattWrite(movella_dot.CONTROL_CHAR, movella_dot.stop_command())]

    def decode(self, packet: bytes) -> list[DecodedSample]:
        return movella_dot.decode_mode20(packet)


class WitMotionDriver(Driver):
    """Data frames stream by themselves; the magnetometer is polled at ``mag_poll_hz``."""

    name = "witmotion"
    service = witmotion.SERVICE
    notify_char = witmotion.NOTIFY_CHAR
    name_prefixes = ("WT901", "BWT901", "WT")

    def __init__(self, rate_hz: float = 50.0, mag_poll_hz: float = 10.0) -> None:
        self.rate_hz = rate_hz
        self.mag_poll_hz = mag_poll_hz
        self._mag: Vec3 = NAN3

    def poll(self) -> tuple[float, GattWrite] | None:
        return (1.0 / self.mag_poll_hz, GattWrite(witmotion.WRITE_CHAR, witmotion.POLL_MAG, False))

    def decode(self, packet: bytes) -> list[DecodedSample]:
        out: list[DecodedSample] = []
        for item in witmotion.decode_frames(packet):
            if isinstance(item, witmotion.MagReading):
                self._mag = item.mag
            else:
                # Until the first poll answer the magnetometer columns are NaN.
                out.append(DecodedSample(acc=item.acc, gyr=item.gyr, mag=self._mag))
        return out


class PandletDriver(Driver):
    name = "pandlet"

    def __init__(self, profile: PandletProfile | None = None) -> None:
        self.profile = profile if profile is not None else load_profile()
        self.service = self.profile.service
        self.notify_char = self.profile.data_char
        self.rate_hz = self.profile.rate_hz
        self.name_prefixes = self.profile.names
        self.counter_modulus = self.profile.counter_modulus

    def _writes(self, payloads: tuple[bytes, ...]) -> list[GattWrite]:
        if self.profile.control_char is None:
            return []
        return [GattWrite(self.profile.control_char, p) for p in payloads]

    def start_writes(self) -> list[GattWrite]:
        return self._writes(self.profile.start_writes)

    def stop_writes(self) -> list[GattWrite]:
        return self._writes(self.profile.stop_writes)

    def decode(self, packet: bytes) -> list[DecodedSample]:
        return self.profile.decode(packet)


DRIVER_NAMES: tuple[str, ...] = ("pandlet", "thingy52", "movella-dot", "witmotion")


def make_driver(
    name: str, rate_hz: float | None = None, profile_path: Path | None = None
) -> Driver:
    """A fresh driver instance; ``rate_hz`` overrides the default where it is settable."""
    if name == "pandlet":
        return PandletDriver(load_profile(profile_path))
    if name == "thingy52":
        return Thingy52Driver(rate_hz or 100.0)
    if name == "movella-dot":
        return MovellaDotDriver(rate_hz or 60.0)
    if name == "witmotion":
        return WitMotionDriver(rate_hz or 50.0)
    raise ValueError(f"unknown driver {name!r}; choose one of {', '.join(DRIVER_NAMES)}")
