"""``CalibrationWizard``: from strapping on the sensors to tracking, with live guidance.

The calibration itself is a Qt-free ``CalibrationSession``
(``threedarm_gui.core.calibration_session.session``) fed with every live sample; the
wizard and its pages observe it (its events move the wizard on; the pages' 10 Hz timer
only repaints what they show). The wizard runs on a *host* (``WizardHost``, the main
window): it connects sensors through it and on Accept hands it the calibration with its
quality report and subject. With simulated sensors a ``SimulatedSubject``
(``devices.sim_scenarios``) acts out what the session asks, well or with the mistake
chosen on the Sensors page (or given as ``execution=``), so the whole flow is demonstrable
and testable.

Pages: Sensors → Subject → Still pose → Swing (any orientation only) → Result; Redo goes
back to the still pose.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any, Protocol

from PySide6.QtCore import QSettings, QStandardPaths, QTimer
from PySide6.QtWidgets import QWidget, QWizard

from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.calibration_session import session as cs
from threedarm_gui.core.calibration_session.live_signals import (
    Identification,
)
from threedarm_gui.core.calibration_session.outcome import LengthsAgain, Outcome
from threedarm_gui.core.calibration_session.session import CalibrationSession, SubjectSettings
from threedarm_gui.core.samples import ImuSample
from threedarm_gui.core.segment_lengths import DEFAULT_LOWER_LENGTH_M, DEFAULT_UPPER_LENGTH_M
from threedarm_gui.devices.base import DeviceInfo, SampleSource
from threedarm_gui.devices.relabel import exchanged
from threedarm_gui.devices.sim_scenarios import SimulatedSubject
from threedarm_gui.devices.simulated import Scenario, SimulatedArm, SimulatorFactory
from threedarm_gui.storage.calibration_store import CalibrationStore, SavedCalibration
from threedarm_gui.ui.device_policy import setting_float
from threedarm_gui.ui.wizard.pages import (
    RESULT_PAGE,
    SENSORS_PAGE,
    STILL_PAGE,
    SUBJECT_PAGE,
    SWING_PAGE,
    ResultPage,
    SensorsPage,
    StillPosePage,
    SubjectPage,
    SwingPage,
)

log = logging.getLogger(__name__)

SWING_TIMEOUT_S = cs.SWING_TIMEOUT_S
__all__ = [
    "RESULT_PAGE",
    "SENSORS_PAGE",
    "STILL_PAGE",
    "SUBJECT_PAGE",
    "SWING_PAGE",
    "CalibrationWizard",
    "WizardHost",
]


class LiveFeed(Protocol):
    """What the wizard needs of the host's live session."""

    @property
    def sources(self) -> dict[str, SampleSource]: ...

    @property
    def connected(self) -> bool: ...

    def add_listener(self, f: Callable[[ImuSample], None]) -> None: ...

    def remove_listener(self, f: Callable[[ImuSample], None]) -> None: ...


class WizardHost(Protocol):
    """What the wizard needs of the window it runs on: the live samples, connecting
    sensors, the remembered subject settings, and a place to apply and report."""

    settings: QSettings
    still_s: float

    @property
    def live(self) -> LiveFeed: ...

    @property
    def sim_arm(self) -> SimulatedArm | None: ...

    def run_task(self, coro: Coroutine[Any, Any, Any]) -> Any: ...

    async def connect_simulated(self, movement: str = "free") -> None: ...

    async def scan(self, kind: str) -> list[DeviceInfo]: ...

    async def connect_devices(self, kind: str, upper: DeviceInfo, lower: DeviceInfo) -> None: ...

    async def connect_sources(self, sources: dict[str, SampleSource]) -> None: ...

    def set_side(self, side: str) -> None: ...

    def use_calibration(
        self,
        calibration: BodyCalibration,
        quality: dict[str, Any],
        *,
        subject_code: str,
        store: CalibrationStore,
        lengths_again: LengthsAgain | None = None,
    ) -> None: ...

    def show_error(self, message: str) -> None: ...

    def show_message(self, message: str, timeout_ms: int = 0) -> None: ...


def calibrations_folder() -> Path:
    """The app data folder where saved calibrations live."""
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
    return Path(base or Path.home() / ".threedarm")


class CalibrationWizard(QWizard):
    """The calibration wizard on ``host``.

    ``execution``: what a simulated person does (``sim_scenarios.EXECUTIONS``); ``still_s``:
    still pose length (default: the host's); ``store``: saved calibrations (default: the app
    data folder); ``seed``: the simulated person's random mounting.
    """

    def __init__(
        self,
        host: WizardHost,
        *,
        execution: str = "good",
        still_s: float | None = None,
        store: CalibrationStore | None = None,
        seed: int = 0,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent if parent is not None else host)  # type: ignore[arg-type]
        self.setWindowTitle("3DArm — Calibrate")
        self.setWizardStyle(QWizard.WizardStyle.ClassicStyle)
        self.resize(940, 660)
        self.host = host
        self.execution = execution
        self.seed = seed
        self.store = store or CalibrationStore(calibrations_folder())
        settings = host.settings
        self.side = str(settings.value("side", "right"))
        self.subject_code = str(settings.value("subject_code", ""))
        self.mounting = "any"
        self.session = CalibrationSession(
            still_s=float(still_s if still_s is not None else host.still_s),
            default_upper_length_m=setting_float(
                settings, "upper_length_m", DEFAULT_UPPER_LENGTH_M
            ),
            default_lower_length_m=setting_float(
                settings, "lower_length_m", DEFAULT_LOWER_LENGTH_M
            ),
        )
        self.previous: SavedCalibration | None = None
        self.subject: SimulatedSubject | None = None
        self._before: tuple[SimulatedArm, SimulatorFactory, Scenario] | None = None
        self.busy = False  # connecting

        self.sensors_page = SensorsPage()
        self.subject_page = SubjectPage()
        self.still_page = StillPosePage()
        self.swing_page = SwingPage()
        self.result_page = ResultPage()
        for pid, page in (
            (SENSORS_PAGE, self.sensors_page),
            (SUBJECT_PAGE, self.subject_page),
            (STILL_PAGE, self.still_page),
            (SWING_PAGE, self.swing_page),
            (RESULT_PAGE, self.result_page),
        ):
            self.setPage(pid, page)
        self.setStartId(SENSORS_PAGE)
        self.setButtonText(QWizard.WizardButton.FinishButton, "Accept and start tracking")
        self.setButtonText(QWizard.WizardButton.CustomButton1, "Redo")
        self.customButtonClicked.connect(self._on_custom_button)
        self.finished.connect(self._on_finished)

        self.session.phase_changed.connect(self._on_phase)
        self.session.identified.connect(self._on_identified)
        self.session.action_requested.connect(self._act)
        host.live.add_listener(self.session.push)
        self.timer = QTimer(self)  # repaints the current page; the session needs no timer
        self.timer.setInterval(100)
        self.timer.timeout.connect(self._repaint)
        self.timer.start()

    # -- the session's state, as the pages and tests read it ---------------------------------
    @property
    def still_s(self) -> float:
        return self.session.still_s

    @property
    def default_upper_length_m(self) -> float:
        return self.session.default_upper_length_m

    @property
    def default_lower_length_m(self) -> float:
        return self.session.default_lower_length_m

    @property
    def outcome(self) -> Outcome | None:
        return self.session.outcome

    @property
    def mode(self) -> str:
        """``previous`` | ``aligned`` | ``swing``: how this calibration is made."""
        return self.session.mode

    # -- following the session -------------------------------------------------------------
    def _repaint(self) -> None:
        tick = getattr(self.currentPage(), "tick", None)
        if tick is not None:
            tick()

    def _on_phase(self, phase: str) -> None:
        """The session moved on: leave the still pose or swing page it has finished."""
        page = self.currentId()
        if phase == cs.SWING and page == STILL_PAGE:
            self.still_page.finish(gave_up=False)
            self.next()
        elif phase == cs.RESULT and page == STILL_PAGE:
            self.still_page.finish(gave_up=self.session.still_restarts >= cs.MAX_STILL_RESTARTS)
            self.next()
        elif phase == cs.RESULT and page == SWING_PAGE:
            self.swing_page.finish()
            self.next()

    def _on_identified(self, result: Identification) -> None:
        if result.verdict == "swapped":
            self._run(self.host.connect_sources(exchanged(dict(self.host.live.sources))),
                      lambda: self._act("hold_still"))  # fmt: skip
            self.session.reset_meter()
        else:
            self._act("hold_still")

    # -- simulated person ----------------------------------------------------------------------
    @property
    def simulated(self) -> bool:
        """True when the connected sensors are the simulator's."""
        sources = self.host.live.sources
        return (
            self.host.sim_arm is not None
            and bool(sources)
            and all(s.info.driver == "sim" for s in sources.values())
        )

    def _subject(self) -> SimulatedSubject | None:
        arm = self.host.sim_arm
        if not self.simulated or arm is None:
            return None
        if self.subject is None or self.subject.arm is not arm:
            # What the person did before the wizard, to give back if it is cancelled.
            self._before = (arm, arm.simulator_factory, arm.scenario)
            self.subject = SimulatedSubject(
                arm, self.execution, any_orientation=self.mounting == "any", seed=self.seed
            )
        return self.subject

    def set_execution(self, execution: str) -> None:
        self.execution = execution
        if self.subject is not None:
            self.subject.execution = execution

    def _act(self, what: str) -> None:
        subject = self._subject()
        if subject is not None:
            subject.execution = self.execution
            subject.any_orientation = self.mounting == "any"
            getattr(subject, what)()

    # -- sensors page --------------------------------------------------------------------------
    def live_sources(self) -> dict[str, SampleSource]:
        return self.host.live.sources

    def on_sensors_page(self) -> None:
        if self.simulated:
            self._act("hold_still")

    def sensors_ready(self) -> bool:
        return not self.busy and self.host.live.connected and self.session.streaming()

    def _run(self, coro: Coroutine[Any, Any, Any], after: Callable[[], None] | None = None) -> None:
        self.busy = True

        async def wrapped() -> None:
            try:
                await coro
            finally:
                self.busy = False
            if after is not None:
                after()

        self.host.run_task(wrapped())

    def connect_simulated(self) -> None:
        self.host.set_side(self.side)
        self.session.reset_meter()
        self._run(self.host.connect_simulated(), lambda: self._act("hold_still"))

    def scan(self, kind: str) -> None:
        async def go() -> None:
            found = await self.host.scan(kind)
            self.sensors_page.set_devices(found)

        self._run(go())

    def connect_devices(self, kind: str, upper: DeviceInfo, lower: DeviceInfo) -> None:
        self.session.reset_meter()
        if kind == "sim":
            self.connect_simulated()
            return
        self._run(self.host.connect_devices(kind, upper, lower))

    def set_side(self, side: str) -> None:
        if side == self.side:
            return
        self.side = side
        self.host.set_side(side)
        arm = self.host.sim_arm
        if self.simulated and arm is not None and arm.settings.side != side:
            self.connect_simulated()  # the simulated person uses their other arm

    def start_identification(self) -> None:
        self.session.start_identification()

    # -- subject page --------------------------------------------------------------------------
    def saved_for(self, code: str) -> list[SavedCalibration]:
        """Saved calibrations of ``code`` for the chosen side, newest first."""
        if not code:
            return []
        return [e for e in self.store.for_subject(code) if e.side == self.side]

    def set_subject(
        self,
        *,
        code: str,
        mounting: str,
        upper_length_m: float | None,
        lower_length_m: float | None,
        previous: SavedCalibration | None,
    ) -> None:
        self.subject_code = code
        self.mounting = mounting
        self.previous = previous
        self.session.configure(
            SubjectSettings(
                side=self.side,
                mounting=mounting,
                upper_length_m=upper_length_m,
                lower_length_m=lower_length_m,
                previous=previous.body_calibration() if previous is not None else None,
                previous_mounting=previous.mounting if previous is not None else mounting,
            )
        )
        self._act("hold_still")  # with the chosen mounting (the sensors are strapped on now)

    # -- still pose ----------------------------------------------------------------------------
    def start_still_pose(self) -> None:
        self.session.start_still_pose()

    def stop_calibration(self) -> None:
        """Back before the still pose: the session idles, the person holds still."""
        if self.session.phase != cs.IDLE:
            self.session.cancel()
            self._act("hold_still")

    def next_after_still(self) -> int:
        swing = self.mode == "swing" and self.session.phase in (cs.SWING, cs.COMPUTING)
        return SWING_PAGE if swing else RESULT_PAGE

    # -- result --------------------------------------------------------------------------------
    def show_redo(self, on: bool) -> None:
        self.setOption(QWizard.WizardOption.HaveCustomButton1, on)

    def _on_custom_button(self, which: int) -> None:
        if which == QWizard.WizardButton.CustomButton1.value:
            self.redo()

    def redo(self) -> None:
        """Back to the still pose, which starts again."""
        while self.currentId() not in (STILL_PAGE, -1, SENSORS_PAGE):
            self.back()
        if self.currentId() == STILL_PAGE:
            self.still_page.start()

    def accept(self) -> None:
        out = self.outcome
        if self.currentId() != RESULT_PAGE or out is None or not out.ok:
            return
        assert out.calibration is not None
        cal = out.calibration
        quality = out.to_json()
        quality["subject_code"] = self.subject_code
        self.host.use_calibration(
            cal, quality, subject_code=self.subject_code, store=self.store,
            lengths_again=out.lengths_again,
        )  # fmt: skip
        if out.method != "previous":
            try:
                self.store.add(self.subject_code, out.mounting, cal, quality)
            except OSError as exc:
                self.host.show_error(f"The calibration is in use but could not be saved: {exc}")
        self._act("move_freely")
        self.host.show_message(
            f"Calibrated ({out.mounting} mounting, score {out.score}): tracking.", 10000
        )
        super().accept()

    def _on_finished(self, result: int) -> None:
        self.timer.stop()
        self.host.live.remove_listener(self.session.push)
        self.session.close()
        if result != QWizard.DialogCode.Accepted.value:
            self._give_back_the_person()

    def _give_back_the_person(self) -> None:
        """Cancelled: the simulated person does again what they did before the wizard
        (no swapped sensors or calibration movements left behind)."""
        if self._before is None:
            return
        arm, factory, scenario = self._before
        self._before = None
        if arm is self.host.sim_arm:
            arm.simulator_factory = factory
            arm.act(scenario.movement, **scenario.params)
