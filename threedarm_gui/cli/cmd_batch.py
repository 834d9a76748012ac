"""``threedarm batch``: every session under a folder, in parallel, into one summary table.

Exit status 0 when every session was processed (or up to date), 3 when some failed (they
are listed with their reasons; the others are done), 1 on a user error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from threedarm_gui.cli.errors import UserError

EXIT_SOME_FAILED = 3


def register(sub: Any) -> None:
    from threedarm_gui.cli.cmd_process import add_tracking_options

    p = sub.add_parser(
        "batch",
        help="process every session under a folder (parallel, resumable) into a summary",
        description=(
            "Track every session NAME.csv under DIR (sub-folders included): positions, "
            "joint angles and metrics per session under OUT, and one summary table "
            "OUT/summary.csv and OUT/summary.parquet with a row per session. Sessions "
            "already processed with the same options are skipped; a bad file is listed "
            "with its reason and the others go on."
        ),
    )
    p.add_argument("folder", type=Path, metavar="DIR", help="the study folder")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="folder")
    p.add_argument("--jobs", type=int, metavar="N", help="parallel processes (default: all cores)")
    p.add_argument("--report", action="store_true", help="also a PDF report per session")
    p.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on a Dask cluster (e.g. tcp://host:8786) instead of local processes",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_tracking_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from threedarm_gui.cli.commands import COMMANDS
    from threedarm_gui.exports import batch

    if not args.folder.is_dir():
        raise UserError(f"{args.folder}: no such folder")
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    if args.report and "report" not in COMMANDS:
        raise UserError("--report needs the 'threedarm report' command, which this version lacks")
    for module, extra in (("pandas", "study"), ("pyarrow", "study")) + (
        (("distributed", "study"),) if args.scheduler else ()
    ):
        try:
            __import__(module)
        except ImportError:
            raise UserError(
                f"{module} is not installed: pip install 'threedarm[{extra}]'"
            ) from None
    options = batch.BatchOptions(
        calibration=args.calibration,
        upper_length=args.upper_length,
        lower_length=args.lower_length,
        side=args.side,
        filter=args.filter,
        still=args.still,
        report=args.report,
        imu_calibration=None if args.imu_calibration is None else str(args.imu_calibration),
        no_self_calibration=args.no_self_calibration,
    )
    jobs = batch.find_sessions(args.folder, args.output)
    if not jobs:
        raise UserError(f"{args.folder}: no session files (*.csv) found")
    n_jobs = args.jobs or batch.default_jobs()

    def progress(done: int, total: int, row: dict[str, Any]) -> None:
        if args.quiet:
            return
        if row.get("reused"):
            what = "up to date"
        elif row["status"] == "ok":
            what = f"ok ({row['process_s']:.1f} s)"
        else:
            what = f"FAILED: {row['reason']}"
        print(f"[{done}/{total}] {row['session']}: {what}", file=sys.stderr, flush=True)

    where = f"Dask at {args.scheduler}" if args.scheduler else f"{n_jobs} process(es)"
    if not args.quiet:
        print(f"{len(jobs)} session(s) under {args.folder}, on {where}", file=sys.stderr)
    rows = batch.run_batch(
        jobs, options, n_jobs=n_jobs, scheduler=args.scheduler, progress=progress
    )
    csv, parquet = batch.write_summary(rows, args.output)
    failed = [r for r in rows if r["status"] != "ok"]
    reused = sum(1 for r in rows if r.get("reused"))
    print(
        f"{len(rows) - len(failed)} ok ({reused} up to date), {len(failed)} failed; "
        f"summary: {csv} and {parquet.name}"
    )
    for r in failed:
        print(f"  failed: {r['session']}: {r['reason']}")
    return EXIT_SOME_FAILED if failed else 0
