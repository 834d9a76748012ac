"""``CalibrationWizard``: from strapping on the sensors to tracking, with live guidance.

The wizard runs on the main window's live session (its *host*): it listens to every sample
(``host.live.add_listener``), connects sensors through the host, and on Accept hands the
calibration to ``host.apply_calibration`` (the live tracker is rebuilt with it and tracking
starts; recordings then keep the calibration and its quality report in the sidecar). With
simulated sensors a :class:`~threedarm_gui.devices.sim_scenarios.SimulatedSubject` acts out
what each page asks, well or with the mistake chosen on the Sensors page (or given as
``execution=``), so the whole flow is demonstrable and testable.

Pages: Sensors → Subject → Still pose → Swing (any orientation only) → Result; Redo goes
back to the still pose.
"""

from __future__ import annotations

import logging
import math
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from PySide6.QtCore import QStandardPaths, QTimer
from PySide6.QtWidgets import QWidget, QWizard

from threedarm_gui.core.samples import UPPER, ImuSample, SensorStream
from threedarm_gui.core.swing_calibration import PhaseParams, SwingPhaseTracker
from threedarm_gui.core.swing_calibration.phases import DONE, MOVED, STILL, SWINGING
from threedarm_gui.devices.sim_scenarios import SimulatedSubject
from threedarm_gui.ui.wizard.live_signals import (
    ForearmIdentifier,
    MotionMeter,
    SampleBuffer,
    SlowRiseWatch,
)
from threedarm_gui.ui.wizard.outcome import (
    Outcome,
    aligned_outcome,
    kept_moving_outcome,
    previous_outcome,
    swing_failed_outcome,
    swing_outcome,
)
from threedarm_gui.ui.wizard.pages import (
    ResultPage,
    SensorsPage,
    StillPosePage,
    SubjectPage,
    SwingPage,
)
from threedarm_gui.ui.wizard.relabel import exchanged
from threedarm_gui.ui.wizard.store import CalibrationStore, SavedCalibration

log = logging.getLogger(__name__)

SENSORS_PAGE, SUBJECT_PAGE, STILL_PAGE, SWING_PAGE, RESULT_PAGE = range(5)
#: Still pose: after this many restarts the result page says what to do differently.
MAX_STILL_RESTARTS = 3
#: Rest recorded after the swing's detected end before computing (s): the batch detection
#: needs the arm quiet and down again.
REST_AFTER_SWING_S = 1.0
SWING_TIMEOUT_S = 60.0  # session seconds on the swing page without a complete swing
IDENTIFY_TIMEOUT_S = 20.0


def calibrations_folder() -> Path:
    """The app data folder where saved calibrations live."""
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
    return Path(base or Path.home() / ".threedarm")


class CalibrationWizard(QWizard):
    """The calibration wizard on ``host`` (the ``MainWindow``).

    ``execution``: what a simulated person does (``sim_scenarios.EXECUTIONS``); ``still_s``:
    still pose length (default: the host's); ``store``: saved calibrations (default: the app
    data folder); ``seed``: the simulated person's random mounting.
    """

    def __init__(
        self,
        host: Any,
        *,
        execution: str = "good",
        still_s: float | None = None,
        store: CalibrationStore | None = None,
        seed: int = 0,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent if parent is not None else host)
        self.setWindowTitle("3DArm — Calibrate")
        self.setWizardStyle(QWizard.WizardStyle.ClassicStyle)
        self.resize(940, 660)
        self.host = host
        self.execution = execution
        self.seed = seed
        self.still_s = float(still_s if still_s is not None else getattr(host, "still_s", 10.0))
        self.store = store or CalibrationStore(calibrations_folder())
        settings = host.settings
        self.side = str(settings.value("side", "right"))
        self.subject_code = str(settings.value("subject_code", ""))
        self.default_upper_length_m = float(str(settings.value("upper_length_m", 0.30)))
        self.default_lower_length_m = float(str(settings.value("lower_length_m", 0.35)))
        self.mounting = "any"
        self.upper_length_m: float | None = None
        self.lower_length_m: float | None = None
        self.previous: SavedCalibration | None = None

        self.buffer = SampleBuffer()
        self.meter = MotionMeter()
        self.identifier: ForearmIdentifier | None = None
        self.identification_text = ""
        self._identify_t0 = 0.0
        self.phase_tracker: SwingPhaseTracker | None = None
        self.still_restarts = 0
        self._was_still = False
        self.t_still_start = math.nan
        self._skip_swing = False
        self._swing_t0 = 0.0
        self.slow_rise = SlowRiseWatch()
        self._future: Future[Outcome] | None = None
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="calibration")
        self.outcome: Outcome | None = None
        self.subject: SimulatedSubject | None = None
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

        host.live.add_listener(self._on_sample)
        self.timer = QTimer(self)
        self.timer.setInterval(100)
        self.timer.timeout.connect(self._tick)
        self.timer.start()

    # -- samples and timer -------------------------------------------------------------------
    def _on_sample(self, sample: ImuSample) -> None:
        """Every live sample (event-loop thread): cheap updates only."""
        self.buffer.push(sample)
        self.meter.push(sample)
        if self.identifier is not None:
            self.identifier.push(sample)
        if self.phase_tracker is not None:
            self.phase_tracker.push(sample)

    def _tick(self) -> None:
        if self.identifier is not None:
            self._identification_tick()
        page = self.currentPage()
        tick = getattr(page, "tick", None)
        if tick is not None:
            tick()

    # -- simulated person ----------------------------------------------------------------------
    @property
    def simulated(self) -> bool:
        """True when the connected sensors are the simulator's."""
        arm = getattr(self.host, "sim_arm", None)
        sources = self.host.live.sources
        return (
            arm is not None
            and bool(sources)
            and all(s.info.driver == "sim" for s in sources.values())
        )

    def _subject(self) -> SimulatedSubject | None:
        if not self.simulated:
            return None
        arm = self.host.sim_arm
        if self.subject is None or self.subject.arm is not arm:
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
    def on_sensors_page(self) -> None:
        if self.simulated:
            self._act("hold_still")

    def sensors_ready(self) -> bool:
        live = self.host.live
        return (
            not self.busy
            and live.connected
            and all(self.meter.samples[s] >= 10 for s in ("upper", "lower"))
        )

    def _run(self, coro: Any, after: Any = None) -> None:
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
        self.host.side_box.setCurrentText(self.side)
        self.meter = MotionMeter()
        self._run(self.host.connect_simulated(), lambda: self._act("hold_still"))

    def scan(self, kind: str) -> None:
        async def go() -> None:
            found = await self.host.scan(kind)
            self.sensors_page.set_devices(found)

        self._run(go())

    def connect_devices(self, kind: str, upper: Any, lower: Any) -> None:
        self.meter = MotionMeter()
        if kind == "sim":
            self.connect_simulated()
            return
        self._run(self.host.connect_devices(kind, upper, lower))

    def set_side(self, side: str) -> None:
        if side == self.side:
            return
        self.side = side
        self.host.side_box.setCurrentText(side)
        arm = getattr(self.host, "sim_arm", None)
        if self.simulated and arm is not None and arm.settings.side != side:
            self.connect_simulated()  # the simulated person uses their other arm

    def start_identification(self) -> None:
        self.identifier = ForearmIdentifier()
        self._identify_t0 = self.buffer.last_t()
        self.identification_text = (
            "<b>Now move only the forearm</b>: bend and straighten the elbow, turn the wrist, "
            "keeping the upper arm still…"
        )
        self._act("move_forearm")

    def _identification_tick(self) -> None:
        assert self.identifier is not None
        r = self.identifier.result
        if r.verdict == "ok":
            self.identification_text = (
                f"✔ The forearm sensor is the one labelled forearm (it turned "
                f"{r.lower_deg_s:.0f}°/s, the upper one {r.upper_deg_s:.0f}°/s)."
            )
        elif r.verdict == "swapped":
            self.identification_text = (
                f"⚠ The sensor labelled upper arm moved most ({r.upper_deg_s:.0f}°/s vs "
                f"{r.lower_deg_s:.0f}°/s): the sensors are the other way round. Their labels "
                "have been exchanged."
            )
            self._run(self.host.connect_sources(exchanged(dict(self.host.live.sources))),
                      lambda: self._act("hold_still"))  # fmt: skip
            self.meter = MotionMeter()
        elif self.buffer.last_t() - self._identify_t0 > IDENTIFY_TIMEOUT_S:
            self.identification_text = (
                "Could not tell the sensors apart: move the forearm more (bend the elbow "
                "fully a few times) and try again."
            )
        else:
            return
        self.identifier = None
        if r.verdict != "swapped":
            self._act("hold_still")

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
        if previous is not None:
            cal = previous.body_calibration()
            upper_length_m, lower_length_m = cal.upper_length_m, cal.lower_length_m
        self.upper_length_m = upper_length_m
        self.lower_length_m = lower_length_m
        self._act("hold_still")  # with the chosen mounting (the sensors are strapped on now)

    @property
    def mode(self) -> str:
        """``previous`` | ``aligned`` | ``swing``: how this calibration is made."""
        if self.previous is not None:
            return "previous"
        return "aligned" if self.mounting == "aligned" else "swing"

    # -- still pose ----------------------------------------------------------------------------
    def start_still_pose(self) -> None:
        self.outcome = None
        self._skip_swing = False
        self.still_restarts = 0
        self._was_still = False
        self.t_still_start = math.nan
        self.buffer.clear()
        self.phase_tracker = SwingPhaseTracker(PhaseParams(min_still_s=self.still_s))
        self._act("hold_still")

    def still_pose_tick(self) -> str | None:
        """Advance the still pose; ``"done"`` when it lasted ``still_s``, ``"gave_up"`` after
        too many restarts (the outcome then says so), else None."""
        tracker = self.phase_tracker
        assert tracker is not None
        st = tracker.status
        if st.phase == STILL:
            self._was_still = True
        elif st.phase == MOVED and self._was_still:
            self._was_still = False
            self.still_restarts += 1
        if self.still_restarts >= MAX_STILL_RESTARTS:
            self.outcome = kept_moving_outcome(self.mounting, self.still_restarts, self.still_s)
            self._skip_swing = True
            return "gave_up"
        complete = (st.phase == STILL and st.still_elapsed_s >= self.still_s) or st.phase in (
            SWINGING,
            DONE,
        )
        if not complete:
            return None
        if st.phase == STILL:
            self.t_still_start = st.t - st.still_elapsed_s
        else:
            self.t_still_start = tracker.phases_times.get("t_still_start", st.t - self.still_s)
        if self.mode != "swing":
            self.outcome = self._still_only_outcome()
        return "done"

    def _still_streams(self) -> dict[str, SensorStream]:
        t0 = self.t_still_start
        return self.buffer.streams(t0, t0 + self.still_s)

    def _still_only_outcome(self) -> Outcome:
        streams = self._still_streams()
        if self.previous is not None:
            return previous_outcome(
                self.previous.body_calibration(),
                streams,
                mounting=self.previous.mounting,
                still_s=self.still_s,
            )
        return aligned_outcome(
            streams,
            upper_length_m=self.upper_length_m or self.default_upper_length_m,
            lower_length_m=self.lower_length_m or self.default_lower_length_m,
            side=self.side,
            still_s=self.still_s,
        )

    def next_after_still(self) -> int:
        return SWING_PAGE if self.mode == "swing" and not self._skip_swing else RESULT_PAGE

    # -- swing ---------------------------------------------------------------------------------
    def start_swing(self) -> None:
        self._future = None
        self._swing_t0 = self.buffer.last_t()
        self.slow_rise.start(self.buffer.recent_mean_acc(UPPER, 1.0))
        self._act("swing")

    def swing_tick(self) -> bool:
        """True once the outcome of the swing is known."""
        tracker = self.phase_tracker
        assert tracker is not None
        if self._future is not None:
            if not self._future.done():
                return False
            try:
                self.outcome = self._future.result()
            except Exception as exc:  # shown on the result page, and logged
                log.exception("swing calibration failed")
                self.outcome = swing_failed_outcome(f"The calibration could not be computed: {exc}")
            self._future = None
            return True
        last = self.buffer.last_t()
        st = tracker.status
        if st.phase == DONE:
            t_end = tracker.phases_times.get("t_swing_end", st.t)
            if last >= t_end + REST_AFTER_SWING_S:
                t0 = tracker.phases_times.get("t_still_start", self.t_still_start)
                streams = self.buffer.streams(t0, last)
                self._future = self._executor.submit(
                    swing_outcome,
                    streams,
                    upper_length_m=self.upper_length_m,
                    lower_length_m=self.lower_length_m,
                    side=self.side,
                )
            return False
        if st.phase != SWINGING:
            self.slow_rise.update(last, self.buffer.recent_mean_acc(UPPER, 0.3))
        slow_and_down = (
            self.slow_rise.t_down is not None and last >= self.slow_rise.t_down + REST_AFTER_SWING_S
        )
        if slow_and_down or last - self._swing_t0 > SWING_TIMEOUT_S:
            # No swing seen live (it rose too slowly and is down again, or nothing came in
            # time): let the calibration say why from what was recorded (too slow, too
            # small, no movement), or find the swing the live detector missed. From the
            # accepted still pose: the live tracker restarted its own on the slow motion.
            t0 = self.t_still_start
            if math.isnan(t0):
                t0 = tracker.phases_times.get("t_still_start", self._swing_t0)
            self._future = self._executor.submit(
                swing_outcome,
                self.buffer.streams(t0, last),
                upper_length_m=self.upper_length_m,
                lower_length_m=self.lower_length_m,
                side=self.side,
            )
        return False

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
        h = self.host
        h.subject_edit.setText(self.subject_code)
        h.side_box.setCurrentText(cal.side)
        h.upper_len.setValue(cal.upper_length_m)
        h.lower_len.setValue(cal.lower_length_m)
        h.calibration_store = self.store  # a heading refined later is saved there too
        h.apply_calibration(cal, quality)
        if out.method != "previous":
            try:
                self.store.add(self.subject_code, out.mounting, cal, quality)
            except OSError as exc:
                h.show_error(f"The calibration is in use but could not be saved: {exc}")
        self._act("move_freely")
        h.statusBar().showMessage(
            f"Calibrated ({out.mounting} mounting, score {out.score}): tracking.", 10000
        )
        super().accept()

    def _on_finished(self, _result: int) -> None:
        self.timer.stop()
        self.host.live.remove_listener(self._on_sample)
        self.phase_tracker = None
        self.identifier = None
        self._executor.shutdown(wait=False, cancel_futures=True)
