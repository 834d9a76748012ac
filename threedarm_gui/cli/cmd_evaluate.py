"""``threedarm evaluate``: positions against ground truth or another system (Table 3.2)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from threedarm_gui.cli.main import UserError
from threedarm_gui.core.position_metrics import evaluate_positions, format_table

JOINTS = ("elbow", "wrist")


def register(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="position error against ground truth or another system (mean/std/max, cm)",
        description=(
            "Compare elbow and wrist positions of a processed file (threedarm process OUT.csv) "
            "with a reference that has the columns t,elbow_x..z,wrist_x..z in m (a simulation's "
            "NAME.truth.csv, or another system's positions in the GB frame). Prints per joint the "
            "mean, standard deviation and maximum Euclidean distance in cm, as thesis Table 3.2."
        ),
    )
    p.add_argument("estimate", type=Path, help="positions, e.g. OUT.csv of threedarm process")
    p.add_argument("reference", type=Path, help="reference positions (truth or other system)")
    p.add_argument(
        "--max-lag", type=float, default=0.0, metavar="S",
        help="search a time lag of the reference within ±S seconds (thesis 3.7.2.2)",
    )  # fmt: skip
    p.add_argument(
        "--from", dest="t_from", type=float, default=None, metavar="S",
        help="ignore samples before S seconds (e.g. 10 to skip the still pose)",
    )  # fmt: skip
    p.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    p.set_defaults(func=run)


def load_positions(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time (N,) and joint positions (N, 3) from a CSV with t and <joint>_x/y/z columns."""
    try:
        with path.open(encoding="utf-8") as f:
            header = f.readline().strip().split(",")
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    if "t" not in header:
        raise UserError(f"{path}:1: no 't' column in the header")
    wanted = ["t"] + [f"{j}_{a}" for j in JOINTS for a in "xyz" if f"{j}_x" in header]
    missing = [c for c in wanted if c not in header]
    if missing or len(wanted) == 1:
        raise UserError(f"{path}:1: missing columns {', '.join(missing) or 'elbow_x…wrist_z'}")
    try:
        data = np.loadtxt(
            path, delimiter=",", skiprows=1, usecols=[header.index(c) for c in wanted], ndmin=2
        )
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
    if data.shape[0] < 2:
        raise UserError(f"{path}: fewer than two rows")
    t = data[:, 0]
    joints = {
        j: data[:, [wanted.index(f"{j}_{a}") for a in "xyz"]] for j in JOINTS if f"{j}_x" in wanted
    }
    return t, joints


def run(args: argparse.Namespace) -> int:
    t, est = load_positions(args.estimate)
    t_ref, ref = load_positions(args.reference)
    try:
        errors, lag = evaluate_positions(
            t, est, t_ref, ref, max_lag_s=args.max_lag, t_from=args.t_from
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print(format_table(errors, f"{args.estimate.name} vs {args.reference.name} (lag {lag:+.3f} s)"))
    if args.json:
        args.json.write_text(
            json.dumps({"lag_s": lag, "joints": {e.joint: e.__dict__ for e in errors}}, indent=2)
            + "\n",
            encoding="utf-8",
        )
    return 0
