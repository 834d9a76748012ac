"""Replay of a saved session: processed once with the pipeline, then played on a playhead.

Processing the whole file up front (``process_session``, the same code as ``threedarm
process``) makes scrubbing instant and lets the user reprocess with another filter and
compare: the previous result stays as a grey ghost arm in the 3D view and its wrist
position difference is shown. The 3D view and plots show the playhead's time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QWidget,
)

from threedarm_gui.ui.fusion_worker import POSE_COLUMNS

Array = NDArray[np.float64]
log = logging.getLogger(__name__)


def available_filters(live: bool = False) -> tuple[str, ...]:
    """The pipeline's filter names (``ekf`` first); ``live``: only those that stream."""
    from threedarm_gui.core import pipeline

    names = pipeline.STREAMING_FILTERS if live else pipeline.FILTERS
    return tuple(names)


#: Filters a replay can be (re)processed with, and those the live tracker runs.
FILTERS: tuple[str, ...] = available_filters()
LIVE_FILTERS: tuple[str, ...] = available_filters(live=True)
SPEEDS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


@dataclass
class ReplayData:
    """A processed session: raw rings per sensor (n, 10) and poses (m, len(POSE_COLUMNS))."""

    path: Path
    raw: dict[str, Array]
    poses: Array
    filter_name: str
    meta: dict[str, Any]

    @property
    def t_start(self) -> float:
        return float(self.poses[0, 0]) if len(self.poses) else 0.0

    @property
    def t_end(self) -> float:
        return float(self.poses[-1, 0]) if len(self.poses) else 0.0

    def index_at(self, t: float) -> int:
        """Index of the last pose at or before ``t``."""
        return max(int(np.searchsorted(self.poses[:, 0], t, side="right")) - 1, 0)


def calibration_from_meta(meta: dict[str, Any]) -> Any:
    """The ``BodyCalibration`` recorded in a sidecar, or None (aligned mode from the still pose)."""
    cal = meta.get("calibration")
    if not isinstance(cal, dict):
        return None
    from threedarm_gui.core.body_calibration import BodyCalibration

    try:
        return BodyCalibration.from_json(cal)
    except (KeyError, TypeError, ValueError) as exc:
        log.warning("sidecar calibration not usable (%s): using the still pose", exc)
        return None


def process_file(path: Path, filter_name: str) -> ReplayData:
    """Read and process ``path`` (blocking: run it in an executor)."""
    from threedarm_gui.core.pipeline import TrackerConfig, process_session
    from threedarm_gui.storage import read_session

    session = read_session(path)
    meta = dict(session.meta)
    cfg = TrackerConfig(
        upper_length_m=float(meta.get("upper_length_m", 0.30)),
        lower_length_m=float(meta.get("lower_length_m", 0.35)),
        side=str(meta.get("side", "right")),
        filter=filter_name,
        calibration=calibration_from_meta(meta),
    )
    res = process_session(session.streams, cfg)
    n = len(res.t)
    poses = np.column_stack(
        [
            res.t,
            res.elbow,
            res.wrist,
            res.q_upper,
            res.q_lower,
            res.elbow_flexion_deg,
            res.shoulder_elevation_deg,
            np.zeros(n),
        ]
    ).reshape(n, len(POSE_COLUMNS))
    raw = {
        k: np.column_stack([s.t, s.acc, s.gyr, s.mag]).reshape(len(s), 10)
        for k, s in session.streams.items()
    }
    return ReplayData(Path(path), raw, poses, filter_name, meta)


def wrist_difference_m(a: ReplayData, b: ReplayData) -> float:
    """RMS distance (m) between the wrist tracks of two results, at ``a``'s times."""
    if not len(a.poses) or not len(b.poses):
        return float("nan")
    t = a.poses[:, 0]
    wb = np.column_stack([np.interp(t, b.poses[:, 0], b.poses[:, 4 + i]) for i in range(3)])
    return float(np.sqrt(np.mean(np.sum((a.poses[:, 4:7] - wb) ** 2, axis=1))))


class ReplayBar(QWidget):
    """Play/pause, scrub slider, speed, filter and reprocess controls."""

    play_toggled = Signal(bool)
    scrubbed = Signal(float)  # session time (s)
    speed_changed = Signal(float)
    reprocess_requested = Signal(str)
    close_requested = Signal()

    STEPS = 10_000

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.play_button = QPushButton("Play")
        self.play_button.setCheckable(True)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(0, self.STEPS)
        self.time_label = QLabel("0.0 / 0.0 s")
        self.speed_box = QComboBox()
        for s in SPEEDS:
            self.speed_box.addItem(f"{s:g}×", s)
        self.speed_box.setCurrentIndex(SPEEDS.index(1.0))
        self.filter_box = QComboBox()
        self.filter_box.addItems(list(FILTERS))
        self.reprocess_button = QPushButton("Reprocess")
        self.reprocess_button.setToolTip("Process the session again with the chosen filter")
        self.compare_label = QLabel("")
        self.close_button = QPushButton("Close replay")
        lay = QHBoxLayout(self)
        for w in (
            self.play_button,
            self.slider,
            self.time_label,
            QLabel("Speed"),
            self.speed_box,
            QLabel("Filter"),
            self.filter_box,
            self.reprocess_button,
            self.compare_label,
            self.close_button,
        ):
            lay.addWidget(w, 1 if w is self.slider else 0)
        self._t0 = 0.0
        self._t1 = 1.0
        self._setting = False
        self.play_button.toggled.connect(self._on_play)
        self.slider.valueChanged.connect(self._on_slider)
        self.speed_box.currentIndexChanged.connect(
            lambda _i: self.speed_changed.emit(float(self.speed_box.currentData()))
        )
        self.reprocess_button.clicked.connect(
            lambda: self.reprocess_requested.emit(self.filter_box.currentText())
        )
        self.close_button.clicked.connect(self.close_requested)

    @property
    def speed(self) -> float:
        return float(self.speed_box.currentData())

    def set_range(self, t0: float, t1: float) -> None:
        self._t0, self._t1 = t0, max(t1, t0 + 1e-6)

    def set_time(self, t: float) -> None:
        """Move the slider to ``t`` without emitting ``scrubbed``."""
        self._setting = True
        frac = (t - self._t0) / (self._t1 - self._t0)
        self.slider.setValue(round(min(max(frac, 0.0), 1.0) * self.STEPS))
        self._setting = False
        self.time_label.setText(f"{t - self._t0:.1f} / {self._t1 - self._t0:.1f} s")

    def _on_play(self, playing: bool) -> None:
        self.play_button.setText("Pause" if playing else "Play")
        self.play_toggled.emit(playing)

    def _on_slider(self, value: int) -> None:
        if not self._setting:
            self.scrubbed.emit(self._t0 + (self._t1 - self._t0) * value / self.STEPS)
