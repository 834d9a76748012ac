"""A saved session processed once for replay: raw samples and poses in the rings' columns.

Processing the whole file up front (``process_session``, the same code as ``threedarm
process``, configured by ``core.session_config`` as the CLI is) makes scrubbing instant
and lets a result be compared with another filter's (``wrist_difference_m``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import pipeline
from threedarm_gui.core import pose_layout as col
from threedarm_gui.core.session_config import calibration_from_meta, tracker_config_from_session
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.core.validity import sample_validity
from threedarm_gui.tracking.columns import RAW_COLUMNS
from threedarm_gui.tracking.gap_breaks import with_gap_breaks

Array = NDArray[np.float64]

#: Filters a replay can be (re)processed with (``ekf`` first), and those the live tracker runs.
FILTERS: tuple[str, ...] = tuple(pipeline.FILTERS)
LIVE_FILTERS: tuple[str, ...] = tuple(pipeline.STREAMING_FILTERS)


@dataclass
class ReplayData:
    """A processed session: raw rows per sensor (n, len(RAW_COLUMNS)) and poses
    (m, len(pose_layout.LIVE_POSE_COLUMNS)) as the live rings hold them (arrival time 0), both in
    session time (s); ``validity`` (m,) each pose's ``core.validity.Validity`` code (also
    the poses' ``VALIDITY`` column) and
    ``plot_poses`` the poses with gaps and unmeasured stretches blanked for plotting
    (``tracking.gap_breaks``)."""

    path: Path
    raw: dict[str, Array]
    poses: Array
    filter_name: str
    meta: dict[str, Any]
    validity: NDArray[np.int8]
    plot_poses: Array

    @property
    def t_start(self) -> float:
        return float(self.poses[0, col.T]) if len(self.poses) else 0.0

    @property
    def t_end(self) -> float:
        return float(self.poses[-1, col.T]) if len(self.poses) else 0.0

    def index_at(self, t: float) -> int:
        """Index of the last pose at or before ``t`` (s)."""
        return max(int(np.searchsorted(self.poses[:, col.T], t, side="right")) - 1, 0)


def process_file(path: Path, filter_name: str) -> ReplayData:
    """Read and process ``path`` (blocking: run it in an executor). Raises
    ``SessionFormatError`` / ``SessionConfigError`` with a one-line message."""
    from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
    from threedarm_gui.storage import read_session
    from threedarm_gui.storage.imu_calibration_file import (
        corrected_streams,
        sidecar_imu_calibration,
    )

    session = read_session(path)
    meta = dict(session.meta)
    cfg = tracker_config_from_session(
        meta, filter_name=filter_name, calibration=calibration_from_meta(meta)
    )
    # As `threedarm process`: the sidecar's sensor corrections, the accelerometer
    # self-calibration, the heading refinement, the gyro self-calibration. A recorded
    # calibration was made from the accelerometers as they read: they stay so with it.
    cals = sidecar_imu_calibration(meta, Path(path).with_suffix(".json"))
    streams = corrected_streams(session.streams, cals)
    if cfg.calibration is None:
        streams, _ = accel_corrected_streams(streams, set(cals))
    res = pipeline.process_session(streams, tracking_setup(streams, cfg, set(cals)).config)
    codes = sample_validity(res.step_flags, res.outlier)
    poses = col.live_table(res, codes)  # no arrival time in a file: 0
    raw = {
        k: np.column_stack([s.t, s.acc, s.gyr, s.mag]).reshape(len(s), len(RAW_COLUMNS))
        for k, s in session.streams.items()
    }
    return ReplayData(
        Path(path), raw, poses, filter_name, meta, codes, with_gap_breaks(poses, codes)
    )


def wrist_difference_m(a: ReplayData, b: ReplayData) -> float:
    """RMS distance (m) between the wrist tracks of two results, at ``a``'s times."""
    if not len(a.poses) or not len(b.poses):
        return float("nan")
    t = a.poses[:, col.T]
    wrist_b = b.poses[:, col.WRIST]
    wb = np.column_stack([np.interp(t, b.poses[:, col.T], wrist_b[:, i]) for i in range(3)])
    return float(np.sqrt(np.mean(np.sum((a.poses[:, col.WRIST] - wb) ** 2, axis=1))))
