"""IMU calibration files (``threedarm imu-calibrate``) and the sidecar key that carries them.

File (JSON, UTF-8)::

    {"format": "threedarm-imu-calibration/1",
     "source": "poses.csv",
     "sensors": {"upper": {<ImuCalibration.to_json()>}, "lower": {...}}}

A session sidecar may hold the same ``sensors`` object under ``imu_calibration``; the
commands that track a session then correct its samples with it before anything else
(``--imu-calibration FILE`` gives one instead). Readings are corrected at processing time
only: recordings always keep the sensors' raw values.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from threedarm_gui.core.imu_calibration import ImuCalibration
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.storage.atomic import atomic_write_text
from threedarm_gui.storage.errors import SessionFormatError
from threedarm_gui.storage.limited_json import loads_limited

FORMAT = "threedarm-imu-calibration/1"
#: The sidecar key (same content as the file's ``sensors``).
SIDECAR_KEY = "imu_calibration"
MAX_BYTES = 1 << 20


def sensors_from_json(doc: Any, where: str | os.PathLike[str]) -> dict[str, ImuCalibration]:
    """The per-sensor calibrations of a ``sensors`` object; ``SessionFormatError`` naming
    ``where`` and the sensor when one is malformed."""
    if not isinstance(doc, dict):
        raise SessionFormatError(where, None, f"{SIDECAR_KEY}: expected an object of sensors")
    out: dict[str, ImuCalibration] = {}
    for name, value in doc.items():
        if not isinstance(value, dict):
            raise SessionFormatError(where, None, f"{SIDECAR_KEY}.{name}: expected an object")
        try:
            out[str(name)] = ImuCalibration.from_json(value)
        except ValueError as exc:
            raise SessionFormatError(where, None, f"{SIDECAR_KEY}.{name}: {exc}") from None
    return out


def sidecar_imu_calibration(
    meta: dict[str, Any], where: str | os.PathLike[str]
) -> dict[str, ImuCalibration]:
    """The calibrations of a session's sidecar ``meta`` (read from ``where``); {} without."""
    return sensors_from_json(meta[SIDECAR_KEY], where) if SIDECAR_KEY in meta else {}


def read_imu_calibration(path: Path) -> dict[str, ImuCalibration]:
    """Read a file written by :func:`write_imu_calibration`."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SessionFormatError(path, None, f"cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_BYTES:
        raise SessionFormatError(path, None, f"larger than {MAX_BYTES} bytes")
    doc = loads_limited(raw, path, 8)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise SessionFormatError(path, None, f"not an IMU calibration file (format {FORMAT})")
    return sensors_from_json(doc.get("sensors"), path)


def write_imu_calibration(path: Path, cals: dict[str, ImuCalibration], source: str) -> None:
    """Write ``cals`` (by sensor name) atomically."""
    import json

    doc = {
        "format": FORMAT,
        "source": source,
        "sensors": {name: c.to_json() for name, c in cals.items()},
    }
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def corrected_streams(
    streams: dict[str, SensorStream], cals: dict[str, ImuCalibration]
) -> dict[str, SensorStream]:
    """``streams`` with each sensor that has a calibration corrected (others unchanged)."""
    return {n: (cals[n].apply(s) if n in cals else s) for n, s in streams.items()}
