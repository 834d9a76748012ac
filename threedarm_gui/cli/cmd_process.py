"""``threedarm process``: a session in, elbow and wrist positions out (contract)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui import __version__
from threedarm_gui.cli.errors import UserError
from threedarm_gui.core import pose_layout, validity
from threedarm_gui.core.calibration_session.report_json import refinement_to_json
from threedarm_gui.core.pipeline import FILTERS, ProcessResult, process_session
from threedarm_gui.core.session_config import (
    SessionConfigError,
    segment_length,
    session_side,
    tracker_config_from_session,
)
from threedarm_gui.core.still_pose import StillPoseError
from threedarm_gui.core.tracking_setup import swing_rerun, tracking_setup

if TYPE_CHECKING:
    from threedarm_gui.storage import Session

#: The pose columns, then the validity code of each sample (``core.validity.Validity``).
OUT_HEADER = [*pose_layout.POSE_COLUMNS, "validity"]


def _formats() -> list[str]:
    """printf formats per output column: µm for times and positions, 1e-7 for quaternions."""
    fmts = ["%.6f"] * pose_layout.N_POSE + ["%d"]
    for s in (pose_layout.Q_UPPER, pose_layout.Q_LOWER):
        fmts[s] = ["%.7f"] * (s.stop - s.start)
    fmts[pose_layout.ELBOW_FLEXION] = fmts[pose_layout.SHOULDER_ELEVATION] = "%.3f"
    return fmts


def register(sub: Any) -> None:
    p = sub.add_parser(
        "process",
        help="track a session: elbow and wrist positions in the GB frame",
        description=(
            "Track a two-sensor session and write elbow and wrist positions (m, GB frame, "
            "shoulder at the origin) to OUT.csv and the calibration used to OUT.json."
        ),
    )
    p.add_argument(
        "session", type=Path, help="session file NAME.csv (NAME.json beside it optional)"
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="output OUT.csv")
    add_tracking_options(p)
    p.set_defaults(func=run)


def add_tracking_options(p: argparse.ArgumentParser) -> None:
    """The options :func:`track` reads (shared with the commands that track a session)."""
    p.add_argument(
        "--calibration",
        choices=("aligned", "swing"),
        default="aligned",
        help="aligned: sensors aligned with GB, first 10 s still (thesis ch. 3); "
        "swing: any mounting, still pose + one sideways swing (ch. 4)",
    )
    p.add_argument("--upper-length", type=float, metavar="M", help="upper-arm length in m")
    p.add_argument("--lower-length", type=float, metavar="M", help="forearm length in m")
    p.add_argument(
        "--side", choices=("right", "left"), help="which arm (default: sidecar or right)"
    )
    p.add_argument("--filter", choices=FILTERS, default="ekf", help="orientation filter")
    p.add_argument("--still", type=float, default=10.0, metavar="S", help="still pose length, s")
    p.add_argument(
        "--imu-calibration", type=Path, metavar="FILE",
        help="correct the accelerometers and gyroscopes with this file of threedarm "
        "imu-calibrate (default: the sidecar's imu_calibration, if any)",
    )  # fmt: skip
    p.add_argument(
        "--no-self-calibration", action="store_true",
        help="track the readings as they are: no accelerometer or gyroscope errors found "
        "from the session itself (e.g. when the shoulder does not stay put)",
    )  # fmt: skip
    p.add_argument(
        "--min-valid",
        type=float,
        default=validity.MIN_VALID_FRACTION,
        metavar="F",
        help=f"exit with status {validity.EXIT_LOW_VALIDITY} when less than this share of "
        "the samples is valid (default %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    prog = "threedarm process"
    session, result, doubtful = track_with_doubt(args, keep_streams=False)
    codes = validity.sample_validity(result.step_flags, result.outlier, doubtful)
    write_result(args.output, result, source=args.session, filter_name=args.filter, codes=codes)
    for w in session.warnings:
        _warn(f"{prog}: warning: {w}")
    lines, status = validity.session_report(prog, result.t, codes, args.min_valid)
    for line in lines:
        _warn(line)
    return status


def track(args: argparse.Namespace) -> tuple[Session, ProcessResult]:
    """The session file and its tracking result for the options of :func:`register`
    (also what ``export``, ``stream`` and ``batch`` track with)."""
    session, result, _ = track_with_doubt(args)
    return session, result


def track_with_doubt(
    args: argparse.Namespace, *, keep_streams: bool = True
) -> tuple[Session, ProcessResult, bool]:
    """:func:`track`, and whether the calibration is doubtful (a swing whose heading could
    not be refined from the elbow). ``keep_streams`` False: the returned session's streams
    are emptied once the samples are paired (for callers that need only its metadata and
    warnings: a long session's readings then do not stay in memory while the EKF runs)."""
    from threedarm_gui.storage import read_session

    session = read_session(args.session)
    session, imu_calibrated = _with_imu_calibration(session, getattr(args, "imu_calibration", None))
    # Before anything reads the accelerometers (the still pose, the swing).
    from dataclasses import replace

    from threedarm_gui.core.accel_self_calibration import accel_corrected_streams

    self_calibrate = not getattr(args, "no_self_calibration", False)
    accel = None
    if self_calibrate:
        streams, accel = accel_corrected_streams(session.streams, imu_calibrated)
        session = replace(session, streams=streams)
    meta = session.meta
    need = args.calibration == "aligned"
    try:
        side = session_side(meta, args.side)
        lu = segment_length(meta, "upper_length_m", args.upper_length, required=need)
        ll = segment_length(meta, "lower_length_m", args.lower_length, required=need)
    except SessionConfigError as exc:
        raise UserError(f"{args.session}: {exc}") from None
    calib = None
    swing_again = None
    doubtful = False
    prog = f"threedarm {getattr(args, 'command', None) or 'process'}"  # angles, metrics, ...
    if need:
        from threedarm_gui.storage.unit_checks import check_rest_gravity_aligned

        # Aligned mounting: z must read about +g in the still pose; −g is a flipped sign.
        for name, stream in session.streams.items():
            for w in check_rest_gravity_aligned(name, stream):
                _warn(f"{prog}: warning: {args.session}: {w}")
    if args.calibration == "swing":
        from threedarm_gui.core.swing_calibration import CalibrationError, calibrate_swing

        try:
            res = calibrate_swing(session.streams, upper_length_m=lu, lower_length_m=ll, side=side)
        except CalibrationError as exc:
            raise UserError(f"{args.session}: {exc}") from None
        if res.calibration is None:
            # The first failed check's advice, as one plain line.
            raise UserError(
                f"{args.session}: {res.reason or 'the swing calibration failed; record it again'}"
            )
        calib = res.calibration
        swing_again = swing_rerun(upper_length_m=lu, lower_length_m=ll, side=side)
        if res.elbow_axis is not None and not res.elbow_axis.ok:
            doubtful = True
            _warn(f"{prog}: warning: heading not refined: {res.elbow_axis.reason}")
    try:
        cfg = tracker_config_from_session(
            meta,
            filter_name=args.filter,
            upper_length_m=lu,
            lower_length_m=ll,
            side=side,
            calibration=calib,
            still_s=args.still,
            lengths_required=need,
        )
        setup = tracking_setup(
            session.streams, cfg, imu_calibrated, self_calibrate, swing_again=swing_again
        )
        refinement, gyro = setup.heading, setup.gyro
        result = process_session(session.streams, setup.config, release_inputs=not keep_streams)
    except (SessionConfigError, StillPoseError) as exc:
        raise UserError(f"{args.session}: {exc}") from None
    if gyro is not None:
        result.gyro_self_calibration = gyro.to_json()
        if setup.swing_lengths is not None:
            result.gyro_self_calibration["swing_lengths"] = setup.swing_lengths
    if accel is not None:
        result.accel_self_calibration = accel.to_json()
    if refinement is not None:
        result.heading_refinement = refinement_to_json(refinement)
        if not refinement.ok:  # the still-pose calibration, as before the refinement
            _warn(f"{prog}: note: headings not refined from the elbow: {refinement.reason}")
    return session, result, doubtful


def _with_imu_calibration(session: Session, path: Path | None) -> tuple[Session, set[str]]:
    """``session`` with its samples corrected by the IMU calibration of ``path`` or, when
    None, of the sidecar (unchanged when there is neither), and the corrected sensors."""
    from dataclasses import replace

    from threedarm_gui.storage.imu_calibration_file import (
        corrected_streams,
        read_imu_calibration,
        sidecar_imu_calibration,
    )

    if path is not None:
        cals = read_imu_calibration(path)
    else:
        cals = sidecar_imu_calibration(session.meta, session.path.with_suffix(".json"))
    if not cals:
        return session, set()
    return replace(session, streams=corrected_streams(session.streams, cals)), set(cals)


def _warn(line: str) -> None:
    print(line, file=sys.stderr)


def write_result(
    path: Path,
    result: ProcessResult,
    *,
    source: Path,
    filter_name: str,
    codes: NDArray[np.int8] | None = None,
) -> None:
    """OUT.csv (contract columns first, then ``validity``) and OUT.json (the calibration
    used); ``codes`` default: the validity from the result alone."""
    from threedarm_gui.storage import write_table
    from threedarm_gui.storage.atomic import atomic_write_text

    r = result
    if codes is None:
        codes = validity.sample_validity(r.step_flags, r.outlier)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(path, OUT_HEADER, [*pose_layout.pose_columns(r), codes], _formats())
    meta: dict[str, Any] = {
        "format": "threedarm-process/1",
        "source": str(source.name),
        "app_version": __version__,
        "filter": filter_name,
        "samples": len(r),
        "valid_fraction": validity.valid_fraction(codes),
        **r.calibration.to_json(),
    }
    if r.heading_refinement is not None:
        meta["heading_refinement"] = r.heading_refinement
    if r.gyro_self_calibration is not None:
        meta["gyro_self_calibration"] = r.gyro_self_calibration
    if r.accel_self_calibration is not None:
        meta["accel_self_calibration"] = r.accel_self_calibration
    atomic_write_text(path.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
