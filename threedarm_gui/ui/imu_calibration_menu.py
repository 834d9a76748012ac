"""Sensors ▸ "Sensor error calibration…": the IMU calibration file of ``threedarm
imu-calibrate`` for the live sensors.

Chosen, the file is read at once (an error names it); it is applied from the next
connection of the sensors — the still pose and the calibration must then see corrected
readings, so a tracker already running is not switched mid-stream. Recordings keep the raw
readings and carry the calibration in their sidecar (``imu_calibration``), so replay and the
commands correct them the same way. The file's path is remembered for the next start.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import QObject, QSettings
from PySide6.QtGui import QAction
from PySide6.QtWidgets import QFileDialog, QWidget

from threedarm_gui.core.imu_calibration import ImuCalibration
from threedarm_gui.storage.imu_calibration_file import read_imu_calibration
from threedarm_gui.ui.live_session import LiveSession

SETTING = "imu_calibration_file"


class ImuCalibrationMenu(QObject):
    """The menu's two actions; ``message(text)`` and ``error(text)`` tell the user."""

    def __init__(
        self,
        live: LiveSession,
        message: Callable[[str], None],
        error: Callable[[str], None],
        parent: QWidget,
    ) -> None:
        super().__init__(parent)
        self._live, self._message, self._error, self._parent = live, message, error, parent
        self.pending: dict[str, ImuCalibration] | None = None
        self.path: Path | None = None
        self.choose_action = QAction("Sensor &error calibration…", self)
        self.choose_action.setToolTip(
            "Correct the sensors' accelerometer and gyroscope errors with a file of "
            "'threedarm imu-calibrate' (applied from the next connection)"
        )
        self.choose_action.triggered.connect(lambda _c=False: self.choose())
        self.clear_action = QAction("&No sensor error calibration", self)
        self.clear_action.triggered.connect(lambda _c=False: self.clear())

    def restore(self) -> None:
        """Load the file remembered from the last run, if it is still there."""
        saved = str(QSettings().value(SETTING, "", type=str) or "")
        if saved and Path(saved).is_file():
            self.load(Path(saved), quiet=True)

    def choose(self) -> None:
        name, _ = QFileDialog.getOpenFileName(
            self._parent, "Sensor error calibration", "", "IMU calibration (*.json)"
        )
        if name:
            self.load(Path(name))

    def load(self, path: Path, *, quiet: bool = False) -> bool:
        """Read ``path``; on success it applies from the next connection (at once when no
        sensor is connected)."""
        try:
            cals = read_imu_calibration(path)
        except ValueError as exc:
            self._error(f"Sensor error calibration not loaded: {exc}")
            return False
        self.path, self.pending = path, cals
        QSettings().setValue(SETTING, str(path))
        if not self._live.connected:
            self.apply_pending()
        if not quiet:
            when = "now" if not self._live.connected else "from the next connection"
            self._message(
                f"Sensor error calibration {path.name} ({', '.join(sorted(cals))}): applied {when}"
            )
        return True

    def clear(self) -> None:
        self.path, self.pending = None, {}
        QSettings().setValue(SETTING, "")
        if not self._live.connected:
            self.apply_pending()
        self._message("No sensor error calibration from the next connection")

    def apply_pending(self) -> None:
        """Called before sensors connect: the chosen calibration takes effect."""
        if self.pending is not None:
            self._live.imu_calibration = dict(self.pending)
            self.pending = None
