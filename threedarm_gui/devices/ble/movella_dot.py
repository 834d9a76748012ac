"""Movella (Xsens) DOT measurement service, payload mode 20 "rate quantities with mag".

Source: the official ``xsens_dot_server`` ``bleHandler.js`` (UUIDs, control bytes,
offsets): timestamp u32 µs @0, acceleration f32×3 @4, angular velocity f32×3 @16,
magnetic field i16×3 @28 ÷ 4096 — little-endian, 34 bytes (CONFIRMED from the code).
Units: acceleration m/s² and angular velocity °/s as in the DOT user manual (the server
code does not state them; °/s is converted here to rad/s). The magnetic field is in
"arbitrary units" normalised by the on-board calibration; ASSUMPTION: 1 a.u. ≈ the local
earth field, taken as ``MAG_AU_TO_UT`` = 50 µT. Only the direction matters for heading,
so the exact scale does not change orientation results.
"""

from __future__ import annotations

import struct

from threedarm_gui.devices.ble.decoded import DEG, DecodedSample, MalformedPacket

BASE = "1517{:04x}-4947-11e9-8646-d663bd873d93"
CONFIG_SERVICE = BASE.format(0x1000)
MEASUREMENT_SERVICE = BASE.format(0x2000)
CONTROL_CHAR = BASE.format(0x2001)
LONG_PAYLOAD_CHAR = BASE.format(0x2002)
MEDIUM_PAYLOAD_CHAR = BASE.format(0x2003)
SHORT_PAYLOAD_CHAR = BASE.format(0x2004)
BATTERY_CHAR = BASE.format(0x3001)

PAYLOAD_MODE_RATE_WITH_MAG = 20
#: Mode 20 (34 bytes) arrives on the medium-payload characteristic (40-byte slot).
DATA_CHAR = MEDIUM_PAYLOAD_CHAR
PACKET = struct.Struct("<I3f3f3h")
TIMESTAMP_WRAP_S = 2**32 * 1e-6
MAG_AU_TO_UT = 50.0  # ASSUMPTION, see module docstring


def start_command(payload_mode: int = PAYLOAD_MODE_RATE_WITH_MAG) -> bytes:
    """Write to ``CONTROL_CHAR`` to start streaming: [type 1, start 1, payload mode]."""
    return bytes((0x01, 0x01, payload_mode))


def stop_command(payload_mode: int = PAYLOAD_MODE_RATE_WITH_MAG) -> bytes:
    return bytes((0x01, 0x00, payload_mode))


def decode_mode20(packet: bytes) -> list[DecodedSample]:
    """One mode-20 notification → one sample; ``device_time_s`` is the µs timestamp in s."""
    if len(packet) < PACKET.size:
        raise MalformedPacket(f"DOT mode-20 packet has {len(packet)} bytes, expected 34")
    v = PACKET.unpack_from(packet)
    acc = (v[1], v[2], v[3])
    gyr = (v[4] * DEG, v[5] * DEG, v[6] * DEG)
    if not all(abs(x) < 1e6 for x in (*acc, *gyr)):  # NaN/inf or garbage floats
        raise MalformedPacket("DOT mode-20 packet holds non-finite or absurd values")
    k = MAG_AU_TO_UT / 4096.0
    return [
        DecodedSample(
            acc=acc, gyr=gyr, mag=(v[7] * k, v[8] * k, v[9] * k), device_time_s=v[0] * 1e-6
        )
    ]


def encode_mode20(
    t_us: int, acc_ms2: tuple[float, ...], gyr_dps: tuple[float, ...], mag_au: tuple[float, ...]
) -> bytes:
    """The packet a DOT would send (for fixtures and emulators)."""
    mag = [round(m * 4096) for m in mag_au]
    return PACKET.pack(t_us % 2**32, *acc_ms2, *gyr_dps, *mag)
