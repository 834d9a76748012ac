"""WitMotion BWT901BLE / WT901BLECL: UUIDs, 0x55 0x61 data frame and polled magnetometer.

Source: WITMOTION ``WitBluetooth_BWT901BLE5_0`` (service ``ffe5``, notify ``ffe4``, write
``ffe9``). Default 20-byte frame ``55 61`` + 9 × int16 LE: acceleration ÷32768×16 g,
angular velocity ÷32768×2000 °/s, angle ÷32768×180° (angles unused here). CONFIRMED from
the vendor code. The magnetometer is not streamed: writing ``FF AA 27 3A 00`` asks for
registers from 0x3A, answered by a ``55 71`` frame: start register u16, then 8 × int16
(HX, HY, HZ first). ASSUMPTION: magnetometer LSB = ``MAG_LSB_UT`` µT (the vendor does not
document a physical unit for HX..HZ; direction, which is what heading needs, is
unaffected). A notification may hold several 20-byte frames back to back.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from threedarm_gui.devices.ble.decoded import DEG, G0, DecodedSample, MalformedPacket, Vec3

SERVICE = "0000ffe5-0000-1000-8000-00805f9a34fb"
NOTIFY_CHAR = "0000ffe4-0000-1000-8000-00805f9a34fb"
WRITE_CHAR = "0000ffe9-0000-1000-8000-00805f9a34fb"

FRAME_LEN = 20
DATA_FLAG = 0x61
REGISTER_FLAG = 0x71
MAG_REGISTER = 0x3A
POLL_MAG = bytes((0xFF, 0xAA, 0x27, MAG_REGISTER, 0x00))

_DATA = struct.Struct("<9h")
_REG = struct.Struct("<H8h")

ACC_SCALE = 16.0 * G0 / 32768.0  # m/s² per LSB
GYR_SCALE = 2000.0 * DEG / 32768.0  # rad/s per LSB
MAG_LSB_UT = 0.1  # ASSUMPTION, see module docstring


@dataclass(frozen=True, slots=True)
class MagReading:
    """A polled magnetometer answer, µT in sensor axes."""

    mag: Vec3


def decode_frames(packet: bytes) -> list[DecodedSample | MagReading]:
    """Every 20-byte frame of one notification, in order.

    Data frames become ``DecodedSample`` with ``mag=None`` (the driver fills in the last
    polled reading); ``55 71`` answers for register 0x3A become ``MagReading``. Register
    answers for other registers are skipped. Raises ``MalformedPacket`` on a length that
    is not a multiple of 20, a frame without the 0x55 header, or an unknown flag.
    """
    if not packet or len(packet) % FRAME_LEN:
        raise MalformedPacket(f"WitMotion notification has {len(packet)} bytes, not 20·n")
    out: list[DecodedSample | MagReading] = []
    for off in range(0, len(packet), FRAME_LEN):
        head, flag = packet[off], packet[off + 1]
        if head != 0x55:
            raise MalformedPacket(f"WitMotion frame starts with 0x{head:02x}, expected 0x55")
        body = packet[off + 2 : off + FRAME_LEN]
        if flag == DATA_FLAG:
            v = _DATA.unpack(body)
            out.append(
                DecodedSample(
                    acc=(v[0] * ACC_SCALE, v[1] * ACC_SCALE, v[2] * ACC_SCALE),
                    gyr=(v[3] * GYR_SCALE, v[4] * GYR_SCALE, v[5] * GYR_SCALE),
                )
            )
        elif flag == REGISTER_FLAG:
            reg, *vals = _REG.unpack(body)
            if reg == MAG_REGISTER:
                out.append(
                    MagReading((vals[0] * MAG_LSB_UT, vals[1] * MAG_LSB_UT, vals[2] * MAG_LSB_UT))
                )
        else:
            raise MalformedPacket(f"WitMotion frame flag 0x{flag:02x} is not 0x61 or 0x71")
    return out


def encode_data_frame(
    acc_g: tuple[float, ...],
    gyr_dps: tuple[float, ...],
    angle_deg: tuple[float, ...] = (0.0, 0.0, 0.0),
) -> bytes:
    """A ``55 61`` frame for these values (fixtures and emulators)."""
    vals = [round(a / 16 * 32768) for a in acc_g] + [round(g / 2000 * 32768) for g in gyr_dps]
    vals += [round(a / 180 * 32768) for a in angle_deg]
    return bytes((0x55, DATA_FLAG)) + _DATA.pack(*vals)


def encode_mag_frame(mag_raw: tuple[int, int, int]) -> bytes:
    """A ``55 71`` answer for register 0x3A with raw HX, HY, HZ (fixtures and emulators)."""
    return bytes((0x55, REGISTER_FLAG)) + _REG.pack(MAG_REGISTER, *mag_raw, 0, 0, 0, 0, 0)
