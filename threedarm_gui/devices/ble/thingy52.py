"""Nordic Thingy:52 motion service: UUIDs, configuration packet and raw-data decoder.

Source: Nordic-Thingy52-FW ``ble_tms.h`` (UUIDs, config layout) and ``m_motion.c``
(raw packet): 9 × int16 little-endian, accelerometer Q6.10 (÷1024 → g), gyroscope Q11.5
(÷32 → °/s, ``RAW_Q_FORMAT_GYR_COMMA_BITS 5``; a third-party decoder's ÷256 does not match
the firmware define), compass Q12.4 (÷16 → µT). CONFIRMED from the firmware headers.
Axes: the firmware forwards the MPU-9250 driver's vectors unrotated; we take them as the
board's right-handed axes (ASSUMPTION: not checked on hardware). The packet has no
timestamp or counter: timing comes from arrival times (see ``clock_alignment``).
"""

from __future__ import annotations

import struct

from threedarm_gui.devices.ble.decoded import DEG, G0, DecodedSample, MalformedPacket

BASE = "ef68{:04x}-9b35-4933-9b10-52ffa9740042"
MOTION_SERVICE = BASE.format(0x0400)
CONFIG_CHAR = BASE.format(0x0401)
RAW_CHAR = BASE.format(0x0406)
#: The Thingy advertises its configuration service, not the motion service.
ADVERTISED_SERVICE = BASE.format(0x0100)

RAW_PACKET = struct.Struct("<9h")
CONFIG_PACKET = struct.Struct("<HHHHB")

ACC_SCALE = G0 / 1024.0  # Q6.10 g → m/s²
GYR_SCALE = DEG / 32.0  # Q11.5 °/s → rad/s
MAG_SCALE = 1.0 / 16.0  # Q12.4 µT → µT


def config_packet(
    motion_hz: int,
    pedometer_ms: int = 1000,
    temperature_comp_ms: int = 500,
    magnetometer_comp_ms: int = 500,
    wake_on_motion: bool = False,
) -> bytes:
    """The 9-byte motion configuration (``ble_tms_config_t``); ``motion_hz`` 5–200."""
    if not 5 <= motion_hz <= 200:
        raise ValueError(f"Thingy:52 motion frequency must be 5–200 Hz, got {motion_hz}")
    return CONFIG_PACKET.pack(
        pedometer_ms, temperature_comp_ms, magnetometer_comp_ms, motion_hz, int(wake_on_motion)
    )


def decode_raw(packet: bytes) -> list[DecodedSample]:
    """One raw-data notification (18 bytes) → one sample in m/s², rad/s, µT."""
    if len(packet) != RAW_PACKET.size:
        raise MalformedPacket(f"Thingy:52 raw packet has {len(packet)} bytes, expected 18")
    v = RAW_PACKET.unpack(packet)
    return [
        DecodedSample(
            acc=(v[0] * ACC_SCALE, v[1] * ACC_SCALE, v[2] * ACC_SCALE),
            gyr=(v[3] * GYR_SCALE, v[4] * GYR_SCALE, v[5] * GYR_SCALE),
            mag=(v[6] * MAG_SCALE, v[7] * MAG_SCALE, v[8] * MAG_SCALE),
        )
    ]


def encode_raw(
    acc_g: tuple[float, ...], gyr_dps: tuple[float, ...], mag_ut: tuple[float, ...]
) -> bytes:
    """The packet the firmware would send for these values (for fixtures and emulators)."""
    vals = [round(a * 1024) for a in acc_g] + [round(g * 32) for g in gyr_dps]
    vals += [round(m * 16) for m in mag_ut]
    return RAW_PACKET.pack(*vals)
