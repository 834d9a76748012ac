"""The main window: sensors panel, live 3D arm, live plots, recording and session list.

Live data flows sources → ``LiveSession`` (recorder + bounded queue) → ``FusionWorker`` →
ring buffers; this window pulls from the rings on its own repaint timer. Replay shows a
processed session on a playhead instead. Asynchronous work (scan, connect) runs as tasks on
the qasync loop; their errors, like the worker's, reach the user (status bar + message box)
and the log.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

from PySide6.QtCore import QByteArray, QSettings, QStandardPaths, Qt, QTimer
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QComboBox,
    QDockWidget,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QFrame,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QScrollArea,
    QVBoxLayout,
    QWidget,
)

from threedarm_gui import __version__
from threedarm_gui.core import pose_layout as col
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.calibration_session.outcome import LengthsAgain
from threedarm_gui.core.segment_lengths import (
    DEFAULT_LOWER_LENGTH_M,
    DEFAULT_UPPER_LENGTH_M,
    PLAUSIBLE_LENGTH_M,
)
from threedarm_gui.devices.base import DeviceInfo, DeviceStatus
from threedarm_gui.devices.simulated import SimulatedArm
from threedarm_gui.storage.calibration_store import CalibrationStore
from threedarm_gui.storage.recorder import RecordingMeta
from threedarm_gui.storage.subject_codes import remember_subject_code
from threedarm_gui.tracking.gap_breaks import with_gap_breaks
from threedarm_gui.tracking.kernel_warmup import shared_warmup
from threedarm_gui.tracking.message_throttle import MessageThrottle
from threedarm_gui.tracking.replay_data import LIVE_FILTERS, ReplayData
from threedarm_gui.tracking.tracker_factory import pipeline_tracker_factory
from threedarm_gui.ui import gui_gc
from threedarm_gui.ui.arm_extras import ArmExtras
from threedarm_gui.ui.arm_view import ArmWindow
from threedarm_gui.ui.calibration_state import CalibrationState
from threedarm_gui.ui.device_policy import DevicePolicy, setting_float
from threedarm_gui.ui.elbow_refinement_live import LiveElbowRefinement
from threedarm_gui.ui.imu_calibration_menu import ImuCalibrationMenu
from threedarm_gui.ui.live_session import LiveSession
from threedarm_gui.ui.lsl_markers import MarkerTasksToggle
from threedarm_gui.ui.lsl_toggle import LslToggle
from threedarm_gui.ui.plots import PlotsPanel
from threedarm_gui.ui.replay import ReplayBar
from threedarm_gui.ui.replay_controller import TRAIL_S, ReplayController
from threedarm_gui.ui.report_export import ReportExporter
from threedarm_gui.ui.results_panel import ResultsPanel
from threedarm_gui.ui.sensors_panel import SensorsPanel
from threedarm_gui.ui.validity_view import ValidityView

log = logging.getLogger(__name__)

SETTINGS_VERSION = 1
MAX_OPEN_DIALOGS = 3  # error message boxes open at once


def default_sessions_folder() -> Path:
    docs = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.DocumentsLocation)
    return Path(docs or Path.home()) / "3DArm sessions"


class MainWindow(QMainWindow):
    """The app's window. ``sim_time_scale`` speeds up simulated sensors (tests, benchmarks)."""

    def __init__(
        self, *, repaint_hz: float = 40.0, sim_time_scale: float = 1.0, still_s: float = 10.0
    ) -> None:
        super().__init__()
        self.setWindowTitle("3DArm")
        self.resize(1280, 800)
        self.settings = QSettings()
        self.sim_time_scale = sim_time_scale
        self.still_s = still_s  # aligned calibration: still pose length (s), sim and tracker
        self.demo_movement = "free"  # what the one-click demo's simulated person does
        self.errors: list[str] = []
        self.notices: list[str] = []
        self._notice_time = -1e9
        self.frames = 0
        self._tasks: set[asyncio.Task[Any]] = set()
        self._painted_total: tuple[int, ...] = ()
        self._boxes: list[QMessageBox] = []
        self._dialogs = MessageThrottle()
        gui_gc.collector().hold(self)  # cycles are freed on this thread only

        # The EKF kernel is compiled once after an install (about 20 s on a small laptop):
        # start now, in a child process, so the first still pose is not followed by a stall.
        self.kernels = shared_warmup()
        self.live = LiveSession(self._make_tracker_factory())
        self.live.recorder.on_failure = self._on_recording_failed
        self.live.error.connect(self.show_error)
        self.live.worker.notice.connect(self.show_notice)
        self.live.worker.phase_changed.connect(self._on_phase)
        self.calibration_state = CalibrationState(self.live, self._make_tracker_factory, self)
        self.calibration_state.progress.connect(self._on_refinement_progress)
        self.calibration_state.notice.connect(self._on_calibration_notice)
        self.calibration_state.lengths_changed.connect(self._on_lengths_changed)
        self.calibration_state.error.connect(self.show_error)
        self._wizard: Any = None

        self._build_widgets()
        self.devices = DevicePolicy(
            self.sensors_panel,
            self.settings,
            self,
            still_s=still_s,
            time_scale=sim_time_scale,
            parent=self,
        )
        self.replayer = ReplayController(
            self.arm_view,
            self.plots,
            self.replay_bar,
            self.replay_dock,
            self.show_message,
            show_marks=self.validity.show,
            parent=self,
        )
        self._build_actions()
        self.resizeDocks(
            [self.plots_dock, self.sensors_dock], [440, 330], Qt.Orientation.Horizontal
        )
        self._default_state = self.saveState()
        self._restore_settings()
        self.imu_menu.restore()
        self.recover_interrupted_recordings()
        self.refresh_sessions()

        self.repaint_timer = QTimer(self)
        self.repaint_timer.setTimerType(Qt.TimerType.PreciseTimer)  # coarse timers drift low
        self.repaint_timer.setInterval(max(int(1000 / repaint_hz), 1))
        self.repaint_timer.timeout.connect(self.refresh_view)
        self.repaint_timer.start()
        self.status_timer = QTimer(self)
        self.status_timer.setInterval(500)
        self.status_timer.timeout.connect(self.update_status)
        self.status_timer.start()

    # -- construction ----------------------------------------------------------------------
    def _build_widgets(self) -> None:
        self.arm_view = ArmWindow(side=str(self.settings.value("side", "right")))
        # The status line above the view says which segments are estimated, not measured.
        self.validity = ValidityView(self.arm_view, self)
        self.setCentralWidget(self.validity.wrap(self.arm_view.container(self)))
        self.arm_extras = ArmExtras(self.arm_view, self)

        self.sensors_panel = SensorsPanel()
        self.sensors_panel.scan_requested.connect(lambda k: self.run_task(self.scan(k)))
        self.sensors_panel.connect_requested.connect(
            lambda k, u, lo: self.run_task(self.connect_devices(k, u, lo))
        )
        self.sensors_panel.disconnect_requested.connect(
            lambda: self.run_task(self.disconnect_sensors())
        )
        self.sensors_panel.act_requested.connect(self.act)
        self.sensors_dock = self._dock(
            "Sensors", self.sensors_panel, Qt.DockWidgetArea.LeftDockWidgetArea
        )

        self.plots = PlotsPanel()
        self.plots_dock = self._dock("Plots", self.plots, Qt.DockWidgetArea.RightDockWidgetArea)
        self.results = ResultsPanel()
        self.results.attach_recorder(self.live.recorder)
        self.results.message.connect(lambda m: self.statusBar().showMessage(m, 10000))
        self.results_dock = self._dock(
            "Results", self.results, Qt.DockWidgetArea.RightDockWidgetArea, scrolls=True
        )
        self.tabifyDockWidget(self.plots_dock, self.results_dock)
        self.plots_dock.raise_()

        rec = QWidget()
        form = QFormLayout(rec)
        self.subject_edit = QLineEdit(str(self.settings.value("subject_code", "")))
        remember_subject_code(self.subject_edit.text())  # never in the log
        self.subject_edit.setPlaceholderText("e.g. S01")
        self.subject_edit.editingFinished.connect(
            lambda: remember_subject_code(self.subject_edit.text())  # never in the log
        )
        self.side_box = QComboBox()
        self.side_box.addItems(["right", "left"])
        self.side_box.setCurrentText(str(self.settings.value("side", "right")))
        self.upper_len = self._length_box(
            setting_float(self.settings, "upper_length_m", DEFAULT_UPPER_LENGTH_M)
        )
        self.lower_len = self._length_box(
            setting_float(self.settings, "lower_length_m", DEFAULT_LOWER_LENGTH_M)
        )
        self.filter_box = QComboBox()
        self.filter_box.addItems(list(LIVE_FILTERS))
        self.filter_box.setCurrentText(str(self.settings.value("filter", "ekf")))
        self.notes_edit = QLineEdit()
        self.record_button = QPushButton("Start recording")
        self.record_button.clicked.connect(self.toggle_recording)
        form.addRow("Subject code", self.subject_edit)
        form.addRow("Side", self.side_box)
        form.addRow("Upper arm (m)", self.upper_len)
        form.addRow("Forearm (m)", self.lower_len)
        form.addRow("Filter", self.filter_box)
        form.addRow("Notes", self.notes_edit)
        form.addRow(self.record_button)
        for w in (self.side_box, self.filter_box):
            w.currentIndexChanged.connect(self._on_tracking_settings)
        for sb in (self.upper_len, self.lower_len):
            sb.valueChanged.connect(self._on_tracking_settings)
        self._dock("Recording", rec, Qt.DockWidgetArea.LeftDockWidgetArea)

        sessions = QWidget()
        lay = QVBoxLayout(sessions)
        self.session_list = QListWidget()
        self.session_list.itemActivated.connect(
            lambda item: self.run_task(self.open_session(Path(item.data(Qt.ItemDataRole.UserRole))))
        )
        lay.addWidget(self.session_list)
        self._dock("Sessions", sessions, Qt.DockWidgetArea.LeftDockWidgetArea)

        self.replay_bar = ReplayBar()
        self.replay_bar.reprocess_requested.connect(lambda f: self.run_task(self.reprocess(f)))
        self.replay_dock = self._dock(
            "Replay", self.replay_bar, Qt.DockWidgetArea.BottomDockWidgetArea
        )
        self.replay_dock.setVisible(False)
        self.statusBar().showMessage("Not connected. Try “Demo: simulated sensors”.")

    def _dock(
        self,
        title: str,
        widget: QWidget,
        area: Qt.DockWidgetArea,
        *,
        scrolls: bool | None = None,
    ) -> QDockWidget:
        """A dock for ``widget``; forms (the left docks by default) scroll on a small screen
        instead of pushing the window past it."""
        dock = QDockWidget(title, self)
        dock.setObjectName(f"dock_{title.lower()}")
        if scrolls if scrolls is not None else area == Qt.DockWidgetArea.LeftDockWidgetArea:
            # Stacked forms: on a small screen (from 1024 × 600) they scroll, not overlap.
            scroll = QScrollArea()
            scroll.setWidgetResizable(True)
            scroll.setFrameShape(QFrame.Shape.NoFrame)
            scroll.setWidget(widget)
            widget = scroll
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        return dock

    @staticmethod
    def _length_box(value: float) -> QDoubleSpinBox:
        sb = QDoubleSpinBox()
        sb.setRange(*PLAUSIBLE_LENGTH_M)
        sb.setSingleStep(0.01)
        sb.setDecimals(3)
        sb.setValue(value)
        return sb

    def _build_actions(self) -> None:
        mb = self.menuBar()
        file_menu = mb.addMenu("&File")
        self.open_action = self._action(file_menu, "&Open session…", self._open_dialog, "Ctrl+O")
        self._action(file_menu, "Sessions &folder…", self._choose_folder)
        self.report_exporter = ReportExporter(
            self,
            lambda: self.replay.path if self.replay is not None else None,
            lambda: self.sessions_folder,
            self.run_task,
            lambda m: self.show_message(m, 10000),
            self.show_error,
        )
        self._action(file_menu, "Export &report…", self.report_exporter.choose)
        file_menu.addSeparator()
        self._action(file_menu, "&Quit", self.close, QKeySequence.StandardKey.Quit)
        dev_menu = mb.addMenu("&Sensors")
        self.demo_action = self._action(
            dev_menu, "&Demo: simulated sensors", lambda: self.run_task(self.connect_simulated())
        )
        self._action(dev_menu, "&Disconnect", lambda: self.run_task(self.disconnect_sensors()))
        self.lsl = LslToggle(self.side_box.currentText, self.show_error, self)
        self.live.worker.pose_listener = self.lsl.on_poses  # pushed as computed, not repainted
        self.side_box.currentTextChanged.connect(self.lsl.side_changed)
        dev_menu.addAction(self.lsl.action)
        self.task_markers = MarkerTasksToggle(
            self.live, self.run_task, lambda m: self.show_message(m, 8000), self.show_error, self
        )
        dev_menu.addAction(self.task_markers.action)
        self.imu_menu = ImuCalibrationMenu(
            self.live, lambda m: self.show_message(m, 8000), self.show_error, self
        )
        self.live.before_connect = self.imu_menu.apply_pending
        dev_menu.addAction(self.imu_menu.choose_action)
        dev_menu.addAction(self.imu_menu.clear_action)
        self.calibrate_action = self._action(
            dev_menu, "&Calibrate…", self.open_calibration_wizard, "Ctrl+K"
        )
        rec_menu = mb.addMenu("&Record")
        self.record_action = self._action(rec_menu, "&Start/Stop", self.toggle_recording, "Ctrl+R")
        view_menu = mb.addMenu("&View")
        for i, name in enumerate(("front", "side", "top", "orbit"), start=1):
            self._action(
                view_menu,
                f"&{name.title()}",
                lambda n=name: self.arm_view.set_preset(n),
                f"Ctrl+{i}",
            )
        view_menu.addSeparator()
        for text, on, slot in (
            ("&Frame the arm", True, self.arm_extras.set_auto_frame),
            ("&Label joint angles", False, self.arm_extras.set_labels),
        ):
            act = view_menu.addAction(text)
            act.setCheckable(True)
            act.setChecked(on)
            act.toggled.connect(slot)
        self._action(view_menu, "&Reset layout", self.reset_layout)
        help_menu = mb.addMenu("&Help")
        self._action(help_menu, "&About 3DArm", self._about)
        tb = self.addToolBar("Main")
        tb.setObjectName("toolbar_main")
        tb.addAction(self.demo_action)
        tb.addAction(self.record_action)
        tb.addAction(self.calibrate_action)
        tb.addAction(self.open_action)

    def _action(self, menu: Any, text: str, slot: Any, shortcut: Any = None) -> QAction:
        act = QAction(text, self)
        if shortcut is not None:
            act.setShortcut(QKeySequence(shortcut))
        act.triggered.connect(lambda _checked=False: slot())
        menu.addAction(act)
        return act

    # -- settings --------------------------------------------------------------------------
    def _restore_settings(self) -> None:
        s = self.settings
        geom, state = s.value("geometry"), s.value("window_state")
        if isinstance(geom, QByteArray):
            self.restoreGeometry(geom)
        if isinstance(state, QByteArray):
            self.restoreState(state)

    def save_settings(self) -> None:
        s = self.settings
        s.setValue("settings_version", SETTINGS_VERSION)
        s.setValue("geometry", self.saveGeometry())
        s.setValue("window_state", self.saveState())
        s.setValue("filter", self.filter_box.currentText())
        s.setValue("side", self.side_box.currentText())
        s.setValue("subject_code", self.subject_edit.text())
        s.setValue("upper_length_m", self.upper_len.value())
        s.setValue("lower_length_m", self.lower_len.value())
        s.sync()

    @property
    def sessions_folder(self) -> Path:
        return Path(str(self.settings.value("sessions_folder", str(default_sessions_folder()))))

    def set_sessions_folder(self, folder: Path) -> None:
        self.settings.setValue("sessions_folder", str(folder))
        self.refresh_sessions()

    def reset_layout(self) -> None:
        self.restoreState(self._default_state)
        self.replay_dock.setVisible(self.replay is not None)

    # -- errors and tasks ------------------------------------------------------------------
    def show_error(self, message: str) -> None:
        """Tell the user (status bar + a non-modal message box) and log it. A repeated
        message, or a burst of them, only reaches the status bar (``MessageThrottle``)."""
        log.error("%s", message)
        self.errors.append(message)
        self.statusBar().showMessage(message, 15000)
        if not self._dialogs.admit(message) or len(self._boxes) >= MAX_OPEN_DIALOGS:
            return
        box = QMessageBox(QMessageBox.Icon.Warning, "3DArm", message, parent=self)
        box.setModal(False)
        box.finished.connect(lambda _r, b=box: self._boxes.remove(b) if b in self._boxes else None)
        self._boxes.append(box)
        box.show()

    def show_notice(self, message: str) -> None:
        """Something the user should know that needs no dialog (status bar + log)."""
        log.warning("%s", message)
        self.notices.append(message)
        self._notice_time = time.monotonic()
        self.statusBar().showMessage(message, 15000)

    def run_task(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        """Run ``coro`` on the loop; an exception becomes ``show_error``."""
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)

        def done(t: asyncio.Task[Any]) -> None:
            self._tasks.discard(t)
            if not t.cancelled() and t.exception() is not None:
                exc = t.exception()
                log.error("task failed", exc_info=exc)
                self.show_error(f"{type(exc).__name__}: {exc}")

        task.add_done_callback(done)
        return task

    # -- devices ---------------------------------------------------------------------------
    def _make_tracker_factory(self, calibration: Any = None) -> Any:
        s = self.settings
        filter_name = str(s.value("filter", LIVE_FILTERS[0]))
        return pipeline_tracker_factory(
            upper_length_m=setting_float(s, "upper_length_m", DEFAULT_UPPER_LENGTH_M),
            lower_length_m=setting_float(s, "lower_length_m", DEFAULT_LOWER_LENGTH_M),
            side=str(s.value("side", "right")),
            filter_name=filter_name if filter_name in LIVE_FILTERS else LIVE_FILTERS[0],
            calibration=calibration,
            still_s=self.still_s,
        )

    def _on_tracking_settings(self, *_: object) -> None:
        self.save_settings()
        if self.side_box.currentText() != self.arm_view.side:
            self.arm_view.set_side(self.side_box.currentText())
        if self.live.connected:
            self.live.set_tracker_factory(self._make_tracker_factory(self.calibration))

    @property
    def sim_arm(self) -> SimulatedArm | None:
        """The simulated person, when the simulated sensors were chosen last."""
        return self.devices.sim_arm

    async def scan(self, kind: str) -> list[DeviceInfo]:
        """Scan for devices of ``kind`` (on the loop: the UI stays live); falls back to
        simulated sensors when that kind is not usable here (``DevicePolicy``)."""
        return await self.devices.scan(kind)

    async def start_default_sources(self) -> None:
        """At start: list Bluetooth sensors when there are any; otherwise connect the simulated
        person, so a first run without hardware shows the app working at once."""
        found = await self.scan("ble")  # falls back to kind "sim" when Bluetooth is unusable
        if self.devices.found_bluetooth(found):
            self.statusBar().showMessage(
                f"Found {len(found)} Bluetooth sensor(s): choose the upper-arm and forearm "
                "sensors, then Connect."
            )
            return
        self.show_notice("No Bluetooth sensors found: showing simulated sensors (demo).")
        await self.connect_simulated(self.demo_movement)

    async def connect_devices(self, kind: str, upper: DeviceInfo, lower: DeviceInfo) -> None:
        await self._connect_sources(await self.devices.open_pair(kind, upper, lower))
        self.devices.remember_pair(kind, upper, lower)

    async def connect_simulated(self, movement: str = "free") -> None:
        """One click demo: simulated person (still pose first, then ``movement``)."""
        self.close_replay()
        await self._connect_sources(self.devices.simulated_sources(movement))

    async def _connect_sources(self, sources: dict[str, Any]) -> None:
        self.close_replay()
        self.calibration_state.forget()
        self.live.set_tracker_factory(self._make_tracker_factory())
        self.statusBar().showMessage("Connecting…")
        await self.live.connect_sources(sources)
        self.sensors_panel.set_connected(True)
        self.plots.clear()
        self.statusBar().showMessage(
            "Streaming. Stand still, arm hanging down, for the still pose…"
        )

    async def disconnect_sensors(self) -> None:
        if self.live.recorder.recording:
            self.toggle_recording()
        await self.live.disconnect_sources()
        self.sensors_panel.set_connected(False)
        self.statusBar().showMessage("Disconnected.", 5000)

    def act(self, movement: str) -> None:
        if self.sim_arm is None:
            self.show_error("Acting out a movement needs the simulated sensors.")
            return
        self.sim_arm.act(movement)
        self.statusBar().showMessage(f"Simulated person: {movement}", 5000)

    def _on_phase(self, phase: str) -> None:
        if phase == "tracking" and not self.kernels.is_ready():
            self.statusBar().showMessage(
                "Calibrated. Preparing the tracking filter (only after an installation)…"
            )
        elif phase == "tracking":
            self.statusBar().showMessage("Calibrated from the still pose: tracking.", 5000)
        elif phase == "still_pose":
            msg = "Still pose: keep the arm hanging down, palm to thigh…"
            if self.notices and time.monotonic() - self._notice_time < 10.0:
                msg = f"{self.notices[-1]} — {msg}"  # keep the reason in view
            self.statusBar().showMessage(msg)

    # -- calibration ---------------------------------------------------------------------
    @property
    def calibration(self) -> BodyCalibration | None:
        """The calibration the live tracker uses (see ``CalibrationState``)."""
        return self.calibration_state.calibration

    @calibration.setter
    def calibration(self, calibration: BodyCalibration | None) -> None:
        self.calibration_state.calibration = calibration

    @property
    def calibration_quality(self) -> dict[str, Any] | None:
        return self.calibration_state.quality

    @property
    def calibration_store(self) -> CalibrationStore | None:
        return self.calibration_state.store

    @property
    def elbow_refinement(self) -> LiveElbowRefinement:
        return self.calibration_state.refinement

    def open_calibration_wizard(self) -> None:
        """Open the calibration wizard: sensors, subject, still pose, swing,
        result; on Accept it calls ``apply_calibration`` and tracking starts."""
        from threedarm_gui.ui.wizard import CalibrationWizard

        if self._wizard is not None and self._wizard.isVisible():
            self._wizard.raise_()
            self._wizard.activateWindow()
            return
        self.close_replay()
        if self._wizard is not None:  # the last one, finished: a child of this window
            self._wizard.deleteLater()  # until deleted (each one holds a few MB)
        self._wizard = CalibrationWizard(self)
        self._wizard.show()

    def use_calibration(
        self,
        calibration: BodyCalibration,
        quality: dict[str, Any],
        *,
        subject_code: str,
        store: CalibrationStore,
        lengths_again: LengthsAgain | None = None,
    ) -> None:
        """The wizard's accepted calibration: show its subject, side and lengths, keep its
        store (a heading refined later is saved there too), and track with it;
        ``lengths_again``: a swing's lengths found again once the gyros are corrected."""
        remember_subject_code(subject_code)
        self.subject_edit.setText(subject_code)
        self.side_box.setCurrentText(calibration.side)
        self.upper_len.setValue(calibration.upper_length_m)
        self.lower_len.setValue(calibration.lower_length_m)
        self.calibration_state.store = store
        self.apply_calibration(calibration, quality, lengths_again=lengths_again)

    def set_side(self, side: str) -> None:
        """Track the ``right`` or ``left`` arm from now on."""
        self.side_box.setCurrentText(side)

    def show_message(self, message: str, timeout_ms: int = 0) -> None:
        """A line in the status bar (for ``timeout_ms`` ms; 0: until the next one)."""
        self.statusBar().showMessage(message, timeout_ms)

    def apply_calibration(
        self,
        calibration: BodyCalibration,
        quality: dict[str, Any] | None = None,
        *,
        lengths_again: LengthsAgain | None = None,
    ) -> None:
        """Track with ``calibration`` from now on; ``quality`` (the wizard's report) goes
        into the sidecar next to it."""
        self.calibration_state.apply(calibration, quality, lengths_again=lengths_again)

    def _on_lengths_changed(self, upper_m: float, lower_m: float) -> None:
        """The calibration's lengths changed while tracking: show them (without the boxes'
        restart of the tracker, which took the new lengths over already)."""
        for box, value in ((self.upper_len, upper_m), (self.lower_len, lower_m)):
            box.blockSignals(True)
            box.setValue(value)
            box.blockSignals(False)
        self.save_settings()

    def _on_refinement_progress(self, message: str) -> None:
        self.sensors_panel.show_notice(message)
        self.statusBar().showMessage(message, 15000)

    def _on_calibration_notice(self, message: str) -> None:
        self.sensors_panel.show_notice(message)
        self.show_notice(message)

    async def connect_sources(self, sources: dict[str, Any]) -> None:
        """Connect ready-made sources (sensor → source), e.g. with exchanged labels."""
        await self._connect_sources(sources)

    # -- recording -------------------------------------------------------------------------
    def recording_meta(self) -> RecordingMeta:
        return RecordingMeta(
            subject_code=self.subject_edit.text(),
            side=self.side_box.currentText(),
            upper_length_m=self.upper_len.value(),
            lower_length_m=self.lower_len.value(),
            notes=self.notes_edit.text(),
            calibration=self.calibration_state.to_json(),
            filter=self.filter_box.currentText(),
        )

    def toggle_recording(self) -> None:
        rec = self.live.recorder
        if rec.recording:
            self.task_markers.poll()  # the marker events up to now are this recording's
            path = self.live.stop_recording()
            self.record_button.setText("Start recording")
            self.statusBar().showMessage(f"Saved {path}", 10000)
            self.refresh_sessions()
            return
        if not self.live.connected:
            self.show_error("Connect sensors before recording.")
            return
        remember_subject_code(self.subject_edit.text())  # never in the log
        try:
            path = self.live.start_recording(self.sessions_folder, self.recording_meta())
        except OSError as exc:
            self.show_error(f"Cannot record in {self.sessions_folder}: {exc}")
            return
        self.record_button.setText("Stop recording")
        self.statusBar().showMessage(f"Recording to {path}")

    def _on_recording_failed(self, exc: OSError) -> None:
        """The recorder stopped itself (full disk, folder gone unwritable): tell the user
        once, from the GUI thread; tracking goes on and the data written so far is kept."""
        message = str(exc)
        QTimer.singleShot(0, lambda: self._recording_stopped_by_error(message))

    def _recording_stopped_by_error(self, message: str) -> None:
        self.record_button.setText("Start recording")
        self.show_error(f"Recording stopped: {message} Tracking continues.")
        self.refresh_sessions()

    def recover_interrupted_recordings(self) -> None:
        """Finalise recordings a crash or a full disk left open in the sessions folder."""
        from threedarm_gui.storage.session_writer import recover_interrupted

        folder = self.sessions_folder
        if not folder.is_dir():
            return
        try:
            reports, failures = recover_interrupted(folder)
        except OSError as exc:
            log.warning("cannot look for interrupted recordings in %s: %s", folder, exc)
            return
        if reports:
            self.statusBar().showMessage(
                f"Recovered {len(reports)} interrupted recording(s) in {folder}", 15000
            )
        for line in failures:
            self.show_error(line)

    def refresh_sessions(self) -> None:
        self.session_list.clear()
        folder = self.sessions_folder
        if not folder.is_dir():
            return
        files = sorted(
            (p for p in folder.glob("*.csv") if not p.name.endswith((".truth.csv", ".out.csv"))),
            key=lambda p: p.stat().st_mtime,
            reverse=True,
        )
        for p in files:
            item = QListWidgetItem(p.stem)
            item.setData(Qt.ItemDataRole.UserRole, str(p))
            item.setToolTip(str(p))
            self.session_list.addItem(item)

    def _choose_folder(self) -> None:
        folder = QFileDialog.getExistingDirectory(
            self, "Sessions folder", str(self.sessions_folder)
        )
        if folder:
            self.set_sessions_folder(Path(folder))

    # -- replay ----------------------------------------------------------------------------
    def _open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Open session", str(self.sessions_folder), "Sessions (*.csv)"
        )
        if path:
            self.run_task(self.open_session(Path(path)))

    @property
    def replay(self) -> ReplayData | None:
        """The session being replayed, or None (live)."""
        return self.replayer.data

    @property
    def replay_t(self) -> float:
        """The replay's playhead (session time, s)."""
        return self.replayer.t

    async def open_session(self, path: Path, filter_name: str | None = None) -> ReplayData:
        """Read and process ``path`` off the UI thread, then show it on the replay bar."""
        if self.live.connected:
            await self.disconnect_sensors()
        return await self.replayer.open(path, filter_name or self.filter_box.currentText())

    async def reprocess(self, filter_name: str) -> None:
        await self.replayer.reprocess(filter_name)

    def close_replay(self) -> None:
        self.replayer.close()

    # -- repaint ---------------------------------------------------------------------------
    def refresh_view(self) -> None:
        """Pull the newest data and redraw (the repaint timer's slot; never blocks)."""
        if self.replayer.active:
            r = self.replay
            self.plots.side = str(r.meta.get("side", "right")) if r else self.plots.side
            self.replayer.advance(time.perf_counter())
            if r is not None and len(r.poses):
                self.results.show_replay(r, r.path, r.poses, self.plots.side, self.replay_t)
                self.arm_extras.update(self.results.current_angles())
            self.frames += 1
            return
        w = self.live.worker
        counts = dict(self.live.produced) if self.live.connected else {}
        total = (w.poses.total, *(r.total for r in w.raw.values()))
        if total == self._painted_total:
            self.validity.tick(counts)  # a silent sensor's time grows
            return
        self._painted_total = total
        n = int(max(self.plots.window_s, TRAIL_S) * 120)
        poses = w.poses.latest(n)
        raw = {k: r.latest(n) for k, r in w.raw.items()}
        # The plots' time goes on with whichever sensor still sends (one may be silent).
        ends = [float(a[-1, 0]) for a in (poses, *raw.values()) if len(a)]
        marks = self.validity.live(poses, counts, max(ends) if ends else None)
        if len(poses):
            last = poses[-1]
            self.arm_view.set_pose(last[col.ELBOW], last[col.WRIST])
            trail = poses[poses[:, col.T] >= last[col.T] - TRAIL_S]
            self.arm_view.set_trails(trail[:, col.ELBOW], trail[:, col.WRIST])
        self.plots.side = self.side_box.currentText()
        shown = with_gap_breaks(poses, poses[:, col.VALIDITY])  # unmeasured: not drawn
        self.plots.show_data(raw, shown, max(ends) if ends else None, marks.spans)
        self.results.show_live(poses, self.side_box.currentText())
        self.arm_extras.update(self.results.current_angles())
        if len(poses):
            self.arm_view.stamp = float(poses[-1, col.ARRIVAL])  # latency measured when painted
        self.frames += 1

    def update_status(self) -> None:
        statuses: dict[str, tuple[str, DeviceStatus]] = {
            k: (s.info.name, s.status()) for k, s in self.live.sources.items()
        }
        self.sensors_panel.show_status(statuses)
        rec = self.live.recorder
        if rec.recording:
            rec.flush()
            counts = ", ".join(f"{k} {v}" for k, v in sorted(rec.counts.items()))
            self.statusBar().showMessage(f"Recording {rec.last_t_s:.1f} s ({counts})")
        dropped = self.live.queue.dropped
        if dropped:
            self.sensors_panel.setToolTip(f"Display skipped {dropped} samples (recording kept all)")

    # -- misc ------------------------------------------------------------------------------
    def _about(self) -> None:
        QMessageBox.about(
            self,
            "About 3DArm",
            f"<b>3DArm {__version__}</b><br>Inertial upper-limb tracking with two 9-axis IMUs."
            "<br>Open source (MIT).",
        )

    async def shutdown(self) -> None:
        self.lsl.close()
        self.task_markers.close()
        self.elbow_refinement.close()
        self.calibration_state.close()
        await self.live.shutdown()
        gui_gc.collector().release(self)  # the worker threads have stopped

    def closeEvent(self, event: QCloseEvent) -> None:
        self.save_settings()
        self.repaint_timer.stop()
        self.status_timer.stop()
        self.task_markers.poll()
        self.live.stop_recording()
        self.lsl.close()
        self.task_markers.close()
        for src in list(self.live.sources.values()):
            # Closing must not wait on the loop; the sources stop with the loop.
            self.run_task(src.stop())
        self.live.worker.request_stop()
        if not self.live.worker.wait(2000):  # busy compiling the kernel (first run only)
            log.info("waiting for the fusion worker to finish compiling")
            self.live.worker.wait(120_000)  # destroyed while running would abort the app
        gui_gc.collector().release(self)  # the worker thread has stopped
        super().closeEvent(event)
