"""``threedarm angles``: a session in, joint angles out (contract: ANGLES.csv).

Also the shared path of ``angles``, ``metrics`` and ``report``: the tracking options of
``process`` and :func:`session_angles` (read + track with ``cmd_process.track``,
then ``core.joint_angles``). Without a thorax sensor the thorax is the calibration's body
frame (GB): the trunk is assumed upright and still.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.cli.errors import UserError
from threedarm_gui.core import validity
from threedarm_gui.core.joint_angles import ANGLE_COLUMNS, THORAX_NOTE, JointAngles, joint_angles
from threedarm_gui.core.pipeline import ProcessResult
from threedarm_gui.core.range_of_motion import Task, tasks_from_meta
from threedarm_gui.core.samples import SensorStream


def add_tracking_options(p: argparse.ArgumentParser) -> None:
    """The session argument and the tracking options of ``threedarm process``."""
    from threedarm_gui.cli.cmd_process import add_tracking_options as process_options

    p.add_argument(
        "session", type=Path, help="session file NAME.csv (NAME.json beside it optional)"
    )
    process_options(p)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "angles",
        help="track a session: ISB and clinical joint angles (deg)",
        description=(
            "Track a two-sensor session and write joint angles (deg) to ANGLES.csv: ISB "
            "shoulder (Y-X-Y) and elbow (Z-X-Y) angles, clinical planar angles and the upper "
            "arm's inclination from gravity. " + THORAX_NOTE
        ),
    )
    add_tracking_options(p)
    p.add_argument("-o", "--output", type=Path, required=True, help="output ANGLES.csv")
    p.set_defaults(func=run)


@dataclass
class SessionAngles:
    """A tracked session's angles: ``tracked`` (N,) marks the valid samples after
    calibration; ``validity`` (N,) holds each sample's ``core.validity.Validity`` code."""

    meta: dict[str, Any]
    side: str
    result: ProcessResult
    angles: JointAngles
    tracked: NDArray[np.bool_]
    tasks: list[Task]
    warnings: list[str]
    validity: NDArray[np.int8]

    @property
    def t(self) -> NDArray[np.float64]:
        return self.result.t


def session_angles(args: argparse.Namespace) -> SessionAngles:
    """Read, track and compute the angles of ``args.session`` (options of ``process``)."""
    from threedarm_gui.cli.cmd_process import track_with_doubt

    # The streams are kept only for finding the swing's end below.
    session, result, doubtful = track_with_doubt(args, keep_streams=args.calibration == "swing")
    codes = validity.sample_validity(result.step_flags, result.outlier, doubtful)
    side = result.calibration.side
    meta, warnings = dict(session.meta), list(session.warnings)
    try:
        tasks = tasks_from_meta(meta, str(Path(args.session).with_suffix(".json")))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    t = result.t
    # The still pose (and with a swing calibration the swing and the rest after it) is the
    # calibration, not tracked movement.
    start = t[0] + args.still if t.size else 0.0
    if args.calibration == "swing" and t.size:
        start = max(start, _swing_end_s(session.streams, float(t[0])))
    del session  # the raw streams (hundreds of MB for a long session) are not needed now
    angles = joint_angles(result.q_upper, result.q_lower, side)
    tracked = t >= start if t.size else np.zeros(0, dtype=bool)
    # Samples carried through a gap or skipped as outliers are not measured movement.
    tracked &= codes <= validity.Validity.CALIBRATION_DOUBTFUL
    if not tracked.any():
        raise UserError(f"{args.session}: nothing tracked after the {args.still:g} s still pose")
    return SessionAngles(meta, side, result, angles, tracked, tasks, warnings, codes)


#: How far into a recording the calibration swing is looked for (s).
SWING_SEARCH_S = 180.0


def _swing_end_s(streams: dict[str, SensorStream], t0: float) -> float:
    """When the arm is back at rest after the calibration swing (session clock, s), found
    as the swing calibration finds it; ``t0`` if it cannot be found."""
    from threedarm_gui.core.swing_calibration import CalibrationError, detect_phases
    from threedarm_gui.core.swing_calibration.signals import resample_streams

    head = {name: s.until(t0 + SWING_SEARCH_S) for name, s in streams.items()}
    try:
        return float(detect_phases(resample_streams(head)).t_swing_end)
    except (CalibrationError, ValueError):
        return t0


def write_angles(path: Path, sa: SessionAngles) -> None:
    """ANGLES.csv: ``t``, ``ANGLE_COLUMNS`` (deg), then ``validity`` (the code of
    ``core.validity.Validity``, as in ``threedarm process``)."""
    from threedarm_gui.storage import write_table

    cols: list[NDArray[Any]] = [sa.t, *sa.angles.columns(), sa.validity]
    fmts = ["%.6f"] + ["%.3f"] * len(ANGLE_COLUMNS) + ["%d"]
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(path, ["t", *ANGLE_COLUMNS, "validity"], cols, fmts)


def run(args: argparse.Namespace) -> int:
    prog = "threedarm angles"
    sa = session_angles(args)
    write_angles(args.output, sa)
    for w in sa.warnings:
        print(f"{prog}: warning: {w}", file=sys.stderr)
    lines, status = validity.session_report(prog, sa.t, sa.validity, args.min_valid)
    for line in lines:
        print(line, file=sys.stderr)
    return status
