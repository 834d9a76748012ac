"""Truth files ``NAME.truth.csv``: write and read (one row per truth sample).

Columns: ``t`` s, elbow and wrist positions (m, GB), ``qu_*``/``ql_*`` segment
orientations in GB, ``su_*``/``sl_*`` sensor orientations in GB ([w, x, y, z]),
``elbow_flexion_deg``, ``pronation_deg`` and ``phase``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import BinaryIO

import numpy as np

from threedarm_gui.sim.movements import PHASES
from threedarm_gui.sim.truth import TruthTrack
from threedarm_gui.storage.atomic import atomic_binary_writer
from threedarm_gui.storage.csv_format import KIND_LABEL, ColumnFormat, RowFormatter

TRUTH_COLUMNS: tuple[str, ...] = (
    "t",
    "elbow_x",
    "elbow_y",
    "elbow_z",
    "wrist_x",
    "wrist_y",
    "wrist_z",
    "qu_w",
    "qu_x",
    "qu_y",
    "qu_z",
    "ql_w",
    "ql_x",
    "ql_y",
    "ql_z",
    "su_w",
    "su_x",
    "su_y",
    "su_z",
    "sl_w",
    "sl_x",
    "sl_y",
    "sl_z",
    "elbow_flexion_deg",
    "pronation_deg",
    "phase",
)
HEADER = ",".join(TRUTH_COLUMNS)


_FORMATS = ("%.6f", *(["%.7f"] * 6), *(["%.8f"] * 16), "%.4f", "%.4f")


def _formatter() -> RowFormatter:
    fmts = [ColumnFormat.parse(f) for f in _FORMATS] + [ColumnFormat(KIND_LABEL, 0)]
    return RowFormatter(fmts, PHASES)


def write_truth_header(f: BinaryIO) -> None:
    """Write the header line of a truth file to a binary stream."""
    f.write((HEADER + "\n").encode("utf-8"))


def write_truth_rows(f: BinaryIO, truth: TruthTrack) -> None:
    """Append the rows of ``truth``: t with 6 decimals, positions 7, quaternions 8, angles 4."""
    names, inverse = np.unique(truth.phase, return_inverse=True)
    unknown = [str(n) for n in names if str(n) not in PHASES]
    if unknown:
        raise ValueError(f"unknown phase label(s) {unknown} (known: {', '.join(PHASES)})")
    labels = np.array([PHASES.index(str(n)) for n in names], dtype=np.int64)[inverse]
    block = np.column_stack(
        [
            truth.t,
            truth.elbow,
            truth.wrist,
            truth.q_upper_gb,
            truth.q_lower_gb,
            truth.q_upper_sensor_gb,
            truth.q_lower_sensor_gb,
            truth.elbow_flexion_deg,
            truth.pronation_deg,
            labels.astype(np.float64),
        ]
    )
    _formatter().write(f, block)


def write_truth(path: str | Path, truth: TruthTrack) -> None:
    """Write ``truth`` to ``path`` (header and all rows), atomically."""
    with atomic_binary_writer(Path(path)) as f:
        write_truth_header(f)
        write_truth_rows(f, truth)


def read_truth(path: str | Path) -> TruthTrack:
    """Load a truth file; raises ``ValueError`` naming the file and line on bad content.

    Columns after the standard ones are ignored; fields the file does not carry (ENU
    orientations, shoulder angles) are ``None``.
    """
    p = Path(path)
    with open(p, encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{p}: empty truth file") from None
        missing = [c for c in TRUTH_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{p}:1: truth header lacks columns {', '.join(missing)}")
        idx = [header.index(c) for c in TRUTH_COLUMNS]
        rows: list[list[float]] = []
        phases: list[str] = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                rows.append([float(row[j]) for j in idx[:-1]])
                phases.append(row[idx[-1]])
            except (ValueError, IndexError) as exc:
                raise ValueError(f"{p}:{line_no}: bad truth row ({exc})") from None
    a = np.asarray(rows, dtype=np.float64).reshape(-1, len(TRUTH_COLUMNS) - 1)
    if len(a) > 1 and np.any(np.diff(a[:, 0]) <= 0):
        bad = int(np.flatnonzero(np.diff(a[:, 0]) <= 0)[0]) + 3
        raise ValueError(f"{p}:{bad}: truth times must increase")
    return TruthTrack(
        t=a[:, 0].copy(),
        elbow=a[:, 1:4].copy(),
        wrist=a[:, 4:7].copy(),
        q_upper_gb=a[:, 7:11].copy(),
        q_lower_gb=a[:, 11:15].copy(),
        q_upper_sensor_gb=a[:, 15:19].copy(),
        q_lower_sensor_gb=a[:, 19:23].copy(),
        elbow_flexion_deg=a[:, 23].copy(),
        pronation_deg=a[:, 24].copy(),
        phase=np.asarray(phases, dtype=np.str_),
    )
