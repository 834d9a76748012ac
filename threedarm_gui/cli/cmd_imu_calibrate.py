"""``threedarm imu-calibrate``: each sensor's accelerometer and gyroscope errors from a
recording of still poses (``core.imu_calibration``), written to a file that ``process``,
``angles``, ``metrics``, ``export`` and ``batch`` apply with ``--imu-calibration``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from threedarm_gui.cli.errors import UserError


def register(sub: Any) -> None:
    p = sub.add_parser(
        "imu-calibrate",
        help="accelerometer and gyroscope errors of each sensor from a recording of still poses",
        description=(
            "Fit each sensor's accelerometer offset, scale and axis coupling and its "
            "gyroscope scale and axis coupling from a recording in which the sensors are "
            "held still, about 2 s each, in at least 9 (better 16) orientations that point "
            "every way, turned in between (see README, 'Sensor errors'). Writes the "
            "corrections to FILE.json; the tracking commands apply them with "
            "--imu-calibration FILE.json."
        ),
    )
    p.add_argument("session", type=Path, help="the recording of the poses, NAME.csv")
    p.add_argument("-o", "--output", type=Path, required=True, help="output FILE.json")
    p.add_argument(
        "--sensor", action="append", metavar="NAME",
        help="calibrate only this sensor (repeatable; default: every sensor in the file)",
    )  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from threedarm_gui.core.imu_calibration import ImuCalibrationError, calibrate_imu
    from threedarm_gui.storage.imu_calibration_file import write_imu_calibration
    from threedarm_gui.storage.session_reader import read_session

    if not Path(args.session).is_file():
        raise UserError(f"{args.session}: no such file")
    session = read_session(args.session)
    for w in session.warnings:
        print(f"threedarm imu-calibrate: warning: {w}", file=sys.stderr)
    names = args.sensor or sorted(session.streams)
    cals = {}
    for name in names:
        if name not in session.streams:
            have = ", ".join(session.streams)
            raise UserError(f"{args.session}: no sensor {name!r} (has {have})")
        try:
            c = calibrate_imu(session.streams[name])
        except ImuCalibrationError as exc:
            raise UserError(f"{args.session}: sensor {name}: {exc}") from None
        cals[name] = c
        print(
            f"{name}: {c.poses} poses; accelerometer offset "
            f"{', '.join(f'{b:+.3f}' for b in c.acc_bias_m_s2)} m/s², fit {c.acc_rms_m_s2:.4f} "
            f"m/s² RMS; gyroscope fit {c.gyro_rms_deg:.2f}° RMS"
        )
    write_imu_calibration(args.output, cals, source=Path(args.session).name)
    return 0
