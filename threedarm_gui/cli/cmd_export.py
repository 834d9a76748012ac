"""``threedarm export``: a tracked session for OpenSim OpenSense, C3D or BVH (contract)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from threedarm_gui.cli.errors import UserError

FORMATS = ("opensense", "c3d", "bvh")


def register(sub: Any) -> None:
    from threedarm_gui.cli.cmd_process import add_tracking_options

    p = sub.add_parser(
        "export",
        help="track a session and export it for OpenSim OpenSense, C3D or BVH",
        description=(
            "Track a session as 'threedarm process' does and write it as an OpenSense folder "
            "(orientation table, calibration row, model, IMU placer and IK settings), a C3D "
            "file (points in mm, angles as analog channels) or a BVH file."
        ),
    )
    p.add_argument("--format", choices=FORMATS, required=True, help="what to write")
    p.add_argument(
        "session", type=Path, help="session file NAME.csv (NAME.json beside it optional)"
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True,
        help="opensense: a folder; c3d: OUT.c3d; bvh: OUT.bvh",
    )  # fmt: skip
    add_tracking_options(p)
    p.set_defaults(func=run)


def tracked_from_args(args: argparse.Namespace) -> Any:
    """The session tracked as ``threedarm process`` tracks it, as a ``TrackedSession``."""
    from threedarm_gui.cli.cmd_process import track_with_doubt
    from threedarm_gui.exports.tracked import TrackedSession

    session, result, doubtful = track_with_doubt(args, keep_streams=False)
    for w in session.warnings:
        print(f"threedarm {args.command}: warning: {w}")
    return TrackedSession(
        name=Path(args.session).stem,
        result=result,
        meta=session.meta,
        still_s=args.still,
        calibration_doubtful=doubtful,
    )


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    suffix = {"c3d": ".c3d", "bvh": ".bvh"}.get(args.format)
    if suffix and out.suffix.lower() != suffix:
        raise UserError(f"{out}: a {args.format} export is written to a NAME{suffix} file")
    if out.exists() and args.format == "opensense" and not out.is_dir():
        raise UserError(f"{out}: an opensense export is a folder, and this is a file")
    tracked = tracked_from_args(args)
    if args.format == "opensense":
        from threedarm_gui.exports.opensense import write_opensense

        files = write_opensense(tracked, out)
        print(f"wrote {files.orientations} and the OpenSense files beside it")
    elif args.format == "c3d":
        from threedarm_gui.exports.c3d_file import write_c3d

        write_c3d(tracked, out)
        print(f"wrote {out}")
    else:
        from threedarm_gui.exports.bvh_file import write_bvh

        write_bvh(tracked, out)
        print(f"wrote {out}")
    return 0
