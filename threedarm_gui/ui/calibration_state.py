"""Where the live calibration lives: which ``BodyCalibration`` the tracker uses, its
quality report, the store it was saved in, and the sidecar of a recording kept in step.

Three sources set it: the tracker's own still-pose calibration (``worker.calibrated``),
the wizard's accepted one (``apply``), and the headings refined from the elbow after a swing
or a still-pose calibration (``LiveElbowRefinement``, started here, taken over by the
running tracker without a restart), and the gyros' scale errors fitted from the
magnetometer beside that refinement (taken over the same way, kept when the headings are
refined after them), and the accelerometers' errors fitted from the arm's motion (the
calibration turned to the corrected readings, which the tracker then corrects; kept the same
way); after a swing calibration, each of these corrections has its lengths found again on
the swing's recording corrected so far, in a worker thread, and taken over the same way.
A calibration is forgotten when new sensors connect.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import shiboken6
from PySide6.QtCore import QObject, QTimer, Signal

from threedarm_gui.core.accel_self_calibration import AccelFit, accel_corrected_calibration
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.calibration_session.outcome import LengthsAgain
from threedarm_gui.core.calibration_session.report_json import REFINEMENT_KEY, wants_refinement
from threedarm_gui.core.tracking_setup import LEVER_FIELDS
from threedarm_gui.storage.calibration_store import CalibrationStore
from threedarm_gui.tracking.sample_queue import Tracker
from threedarm_gui.ui.elbow_refinement_live import LiveElbowRefinement
from threedarm_gui.ui.live_session import LiveSession

#: Where the quality report keeps the live gyro self-calibration's report.
GYRO_KEY = "gyro_self_calibration"
#: ... and the accelerometer self-calibration's.
ACCEL_KEY = "accel_self_calibration"
#: ... and that of a swing's lengths found again on the corrected readings.
LENGTHS_KEY = "swing_lengths_corrected"

log = logging.getLogger(__name__)

TrackerFactoryFor = Callable[[BodyCalibration | None], Callable[[], Tracker]]


class CalibrationState(QObject):
    """The calibration of ``live``; ``factory_for(calibration)`` makes the tracker factory."""

    progress = Signal(str)  # the refinement's progress (a status line)
    notice = Signal(str)  # the refinement's result, or why it gave up
    error = Signal(str)
    lengths_changed = Signal(float, float)  # upper arm, forearm (m), taken over while tracking

    def __init__(
        self, live: LiveSession, factory_for: TrackerFactoryFor, parent: QObject | None = None
    ) -> None:
        super().__init__(parent)
        self.live = live
        self._factory_for = factory_for
        self.calibration: BodyCalibration | None = None
        self.quality: dict[str, Any] | None = None  # the wizard's quality report
        self.store: CalibrationStore | None = None  # the wizard's saved calibrations
        self._own_still_pose = False  # the calibration is the tracker's own still pose
        self._accel_fits: dict[str, AccelFit] = {}  # applied to the current calibration
        # A swing's lengths again on the corrected readings (after each sensor correction
        # found live): what finds them, the last run (with the epoch it was started in: a
        # newer calibration drops its result; a newer run replaces it), and the lengths
        # found (kept when the headings are refined after them).
        self._lengths_again: LengthsAgain | None = None
        self._lengths_run: tuple[Future[Any], int] | None = None
        self._lever: dict[str, Any] = {}
        self._epoch = 0
        self._executor: ThreadPoolExecutor | None = None
        self._poll = QTimer(self)
        self._poll.setInterval(50)
        self._poll.timeout.connect(self._check_lengths)
        self.refinement = LiveElbowRefinement(live, parent=self)
        self.refinement.status_changed.connect(self.progress)
        self.refinement.refined.connect(self._on_heading_refined)
        self.refinement.gave_up.connect(self.notice)
        self.refinement.gyro_calibrated.connect(self._on_gyro_calibrated)
        self.refinement.accel_calibrated.connect(self._on_accel_calibrated)
        live.worker.calibrated.connect(self._on_calibrated)

    def forget(self) -> None:
        """New sensors: no calibration until the still pose or the wizard gives one."""
        self.calibration = None
        self.quality = None
        self._accel_fits = {}
        self._new_epoch(None)
        self.refinement.stop()

    def close(self) -> None:
        """Stop the lengths' worker thread (the window closes)."""
        self._new_epoch(None)
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None

    def apply(
        self,
        calibration: BodyCalibration,
        quality: dict[str, Any] | None,
        *,
        lengths_again: LengthsAgain | None = None,
    ) -> None:
        """Track with ``calibration`` from now on (a new tracker); ``quality`` goes into the
        sidecar beside it. A swing calibration not yet refined starts the refinement.
        ``lengths_again``: the swing's lengths found again, run once the gyro
        self-calibration corrects a gyro (:attr:`Outcome.lengths_again`)."""
        self.calibration = calibration
        self.quality = quality
        self._own_still_pose = False
        self._accel_fits = {}
        self._new_epoch(lengths_again)
        self.live.set_tracker_factory(self._factory_for(calibration))
        self._sync_sidecar()
        if wants_refinement(calibration, quality):
            self.refinement.start(calibration)
        else:  # another calibration, or the refined one itself
            self.refinement.stop()

    def to_json(self) -> dict[str, Any] | None:
        """The calibration (with its quality report) as the sidecar keeps it, or None."""
        cal = self.calibration
        if cal is None:
            return None
        d: dict[str, Any] = cal.to_json()
        if self.quality is not None:
            d["quality"] = self.quality
        return d

    def _sync_sidecar(self) -> None:
        if self.live.recorder.recording:  # calibrated after the recording started
            self.live.recorder.update_meta({"calibration": self.to_json()})

    def _on_calibrated(self, calibration: Any, generation: int) -> None:
        if generation != self.live.worker.generation:
            # From a tracker replaced meanwhile (e.g. the still-pose calibration of the
            # tracker that ran during the wizard, arriving after the wizard's was applied).
            return
        own = calibration is not self.calibration
        if own:
            self.quality = None  # the tracker's own still-pose calibration
            self._accel_fits = {}
            self._new_epoch(None)
        self.calibration = calibration
        self._sync_sidecar()
        if own and wants_refinement(calibration, None):
            # Its samples start at the end of the still pose (the refiner's pre-roll).
            self._own_still_pose = True
            self.refinement.start(calibration)

    def _on_heading_refined(self, calibration: BodyCalibration, report: dict[str, Any]) -> None:
        quality = dict(self.quality or {})
        quality[REFINEMENT_KEY] = report
        calibration = self._with_gyro_matrices(calibration)
        if self._lever:  # found on the corrected gyros after the refiner started
            calibration = dataclasses.replace(calibration, **self._lever)
        # The refiner started from the calibration before the accelerometer fit, if any.
        calibration = accel_corrected_calibration(calibration, self._accel_fits)
        # Same sensors, same mounting, better heading: the running tracker takes it over
        # without a restart (a new tracker would need a new still pose and lose the arm).
        self.calibration = calibration
        self.quality = quality
        # A restart after the tracker's own still pose takes a new still pose, as before.
        later = None if self._own_still_pose else calibration
        self.live.update_calibration(calibration, self._factory_for(later))
        self._sync_sidecar()
        store = self.store
        if store is not None and quality.get("subject_code") and quality.get("mounting"):
            try:  # the next "use a previous calibration" offers the refined one
                store.add(quality["subject_code"], quality["mounting"], calibration, quality)
            except OSError as exc:
                self.error.emit(f"The refined calibration could not be saved: {exc}")
        deg = abs(report["heading_correction_deg"])
        rel = report.get("relative_heading_deg")
        if rel is not None:  # a still-pose calibration: the forearm sensor turned as well
            lag = report.get("lower_time_offset_ms")
            clock = (
                f" Forearm sensor's clock {lag:+.0f} ms from the upper one's, removed."
                if lag is not None and report.get("applied", {}).get("clock_offset")
                else ""
            )
            self.notice.emit(
                f"Headings refined from the elbow: {deg:.1f}° correction, forearm sensor "
                f"{abs(rel):.1f}° more.{clock}"
            )
        else:
            self.notice.emit(f"Heading refined from the elbow: {deg:.1f}° correction.")

    def _with_gyro_matrices(self, calibration: BodyCalibration) -> BodyCalibration:
        """``calibration`` with the gyro matrices the current one has and it lacks (the
        heading refinement started from the calibration before the gyro fit)."""
        cur = self.calibration
        if cur is None:
            return calibration
        keep = {
            k: getattr(cur, k) for k in ("gyro_matrix_upper", "gyro_matrix_lower")
            if getattr(calibration, k) is None and getattr(cur, k) is not None
        }  # fmt: skip
        return dataclasses.replace(calibration, **keep) if keep else calibration

    def _on_gyro_calibrated(self, matrices: dict[str, Any], report: dict[str, Any]) -> None:
        cal = self.calibration
        if cal is None:
            return
        self._take_over(dataclasses.replace(cal, **matrices), GYRO_KEY, report)
        sizes = ", ".join(
            f"{'upper arm' if name == 'upper' else 'forearm'} {fit['max_deviation_pct']:.1f} %"
            for name, fit in report.items() if fit.get("applied")
        )  # fmt: skip
        self.notice.emit(f"Gyro scale errors found from the magnetometer and removed: {sizes}.")
        self._start_lengths()

    # -- a swing's lengths on the corrected gyros ---------------------------------------------
    def _new_epoch(self, lengths_again: LengthsAgain | None) -> None:
        """A new calibration: a run of the last one's lengths is dropped."""
        self._epoch += 1
        self._lengths_again = lengths_again
        self._lengths_run = None
        self._lever = {}
        if shiboken6.isValid(self._poll):  # the window may already be deleted at shutdown
            self._poll.stop()

    def _start_lengths(self) -> None:
        """After a sensor correction: the swing's lengths on the readings corrected so far
        (the lever arms need both the gyros' scale and the accelerometers' bias)."""
        find, cal = self._lengths_again, self.calibration
        if find is None or cal is None:
            return
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="swing-lengths")
        fits = {n: f for n, f in self._accel_fits.items() if f.applied}
        self._lengths_run = (self._executor.submit(find, cal, fits), self._epoch)
        self._poll.start()

    def _check_lengths(self) -> None:
        run = self._lengths_run
        if run is None or not run[0].done():
            return
        self._poll.stop()
        self._lengths_run = None
        fut, epoch = run
        cal = self.calibration
        if epoch != self._epoch or cal is None:
            return
        try:
            found, report = fut.result()
        except Exception as exc:  # optional: the lengths of the swing are kept
            log.exception("the swing's lengths on the corrected gyros failed")
            self.notice.emit(f"Segment lengths not found again ({type(exc).__name__}: {exc}).")
            return
        if not report.get("applied"):
            log.info("swing lengths on the corrected gyros: %s", report)
            return
        self._lever = {k: getattr(found, k) for k in LEVER_FIELDS}
        self._take_over(dataclasses.replace(cal, **self._lever), LENGTHS_KEY, report)
        self.lengths_changed.emit(float(found.upper_length_m), float(found.lower_length_m))
        self.notice.emit(
            "Segment lengths found again on the corrected readings: upper arm "
            f"{100 * found.upper_length_m:.1f} cm (was {100 * report['upper_length_m']:.1f}), "
            f"forearm {100 * found.lower_length_m:.1f} cm "
            f"(was {100 * report['lower_length_m']:.1f})."
        )

    def _on_accel_calibrated(self, fits: dict[str, AccelFit], report: dict[str, Any]) -> None:
        cal = self.calibration
        if cal is None:
            return
        self._accel_fits = dict(fits)
        self._take_over(accel_corrected_calibration(cal, fits), ACCEL_KEY, report)
        self._start_lengths()
        sizes = ", ".join(
            f"{'upper arm' if name == 'upper' else 'forearm'} "
            f"{float(max(abs(fit.bias_m_s2))):.2f} m/s²"
            for name, fit in sorted(fits.items(), reverse=True)
        )  # fmt: skip
        self.notice.emit(f"Accelerometer offsets found from the arm's motion and removed: {sizes}.")

    def _take_over(self, calibration: BodyCalibration, key: str, report: dict[str, Any]) -> None:
        """The running tracker takes ``calibration`` over without a restart (a sensor
        correction found while tracking); ``report`` goes into the quality under ``key``."""
        self.calibration = calibration
        self.quality = {**(self.quality or {}), key: report}
        # A restart after the tracker's own still pose takes a new still pose, as before.
        later = None if self._own_still_pose else calibration
        self.live.update_calibration(calibration, self._factory_for(later))
        self._sync_sidecar()
