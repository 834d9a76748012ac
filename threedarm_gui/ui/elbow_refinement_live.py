"""Live heading refinement from the elbow axis after a swing or still-pose calibration.

A swing cannot see its plane turned about the vertical; elbow flexion during the tracking
that follows can (:class:`~threedarm_gui.core.swing_calibration.ElbowAxisRefiner`). In the
aligned mode the still pose cannot tell a strap turned about the arm from a magnetic offset;
the elbow's hinge can (:class:`~threedarm_gui.core.aligned_refinement.AlignedHeadingRefiner`,
started when the tracker's still pose has calibrated it). Beside it, the
gyros' scale errors are fitted from the magnetometer
(:class:`~threedarm_gui.core.gyro_self_calibration.GyroSelfCalibrator`) and the
accelerometers' offsets and scale errors from the arm's motion
(:class:`~threedarm_gui.core.accel_self_calibration.AccelSelfCalibrator`), as ``threedarm
process`` does for a file. This
module runs them on the live samples of a :class:`~threedarm_gui.ui.live_session.
LiveSession` and hands the refined calibration back to the main window.

Threads: the listener only appends each sample to a list (loop / UI thread, no work). A
timer moves the new samples, in batches, to a one-thread executor that owns the refiner:
its attempts solve a joint-axis fit with the gyros' remaining biases on up to a minute of the
buffer (≈ 80 ms for 12 s of data, ≈ 0.15 s for a minute), which would stall the repaint if
it ran on the UI thread.
"""

from __future__ import annotations

import logging
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Protocol

import shiboken6
from PySide6.QtCore import QObject, QTimer, Signal

from threedarm_gui.core.accel_self_calibration import AccelSelfCalibrator
from threedarm_gui.core.aligned_refinement import AlignedHeadingRefiner
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.calibration_session.report_json import (
    refinement_to_json,
)
from threedarm_gui.core.gyro_self_calibration import GyroSelfCalibrator
from threedarm_gui.core.samples import ImuSample
from threedarm_gui.core.swing_calibration import (
    ElbowAxisRefiner,
    RefinerStatus,
)

log = logging.getLogger(__name__)

#: Samples kept from before the calibration is applied (s): the rest after the swing, in
#: the calibration pose, which the refiner integrates the sensors' relative turn from.
PREROLL_S = 2.0


class _Session(Protocol):
    def add_listener(self, f: Any) -> None: ...
    def remove_listener(self, f: Any) -> None: ...


class LiveElbowRefinement(QObject):
    """Runs an :class:`ElbowAxisRefiner` on the samples of ``session`` after :meth:`start`.

    Signals: ``status_changed(str)`` (the message for the user, when it changes),
    ``refined(BodyCalibration, dict)`` (the refined calibration and its JSON report),
    ``gave_up(str)`` (why, after ``max_tracking_s`` without success),
    ``gyro_calibrated(dict, dict)`` (the applied ``gyro_matrix_*`` fields and the JSON
    report, once the gyro self-calibration has decided and found one),
    ``accel_calibrated(dict, dict)`` (sensor → applied ``AccelFit``, and the JSON report,
    once the accelerometer self-calibration has found one). ``refiner_options``
    go to :class:`ElbowAxisRefiner` (``min_tracking_s``, ``retry_every_s``,
    ``max_tracking_s``, ``limits``).
    """

    status_changed = Signal(str)
    refined = Signal(object, dict)
    gave_up = Signal(str)
    gyro_calibrated = Signal(dict, dict)
    accel_calibrated = Signal(dict, dict)

    def __init__(
        self,
        session: _Session,
        *,
        poll_ms: int = 200,
        preroll_s: float = PREROLL_S,
        parent: QObject | None = None,
        **refiner_options: Any,
    ) -> None:
        super().__init__(parent)
        self._session = session
        self._preroll_s = preroll_s
        self._options = refiner_options
        self._recent: deque[ImuSample] = deque()  # the last preroll_s, always
        self._pending: list[ImuSample] = []  # not yet handed to the refiner
        self._refiner: ElbowAxisRefiner | None = None
        self._gyro: GyroSelfCalibrator | None = None
        self._accel: AccelSelfCalibrator | None = None
        self._future: Future[tuple[RefinerStatus | None, bool, bool]] | None = None
        # An aligned refinement accepted before the gyro matrices were known, and its fit
        # again on the corrected gyros (as a file's, ``tracking_setup.refined_again``).
        self._aligned_done: AlignedHeadingRefiner | None = None
        self._redo: tuple[Future[bool], AlignedHeadingRefiner] | None = None
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="elbow-refiner")
        self.status: RefinerStatus | None = None
        self.busy_s_max = 0.0  # longest batch in the executor (s), for the log / tests
        self._timer = QTimer(self)
        self._timer.setInterval(poll_ms)
        self._timer.timeout.connect(self._tick)
        session.add_listener(self._on_sample)

    @property
    def active(self) -> bool:
        return self._refiner is not None

    @property
    def gyro_active(self) -> bool:
        """The gyro self-calibration is still collecting."""
        return self._gyro is not None

    @property
    def accel_active(self) -> bool:
        """The accelerometer self-calibration is still collecting."""
        return self._accel is not None

    @property
    def refiner(self) -> ElbowAxisRefiner | None:
        """The running refiner (read it only while no batch runs: see :attr:`idle`)."""
        return self._refiner

    @property
    def idle(self) -> bool:
        return self._future is None

    # -- control ---------------------------------------------------------------------------
    def start(self, calibration: BodyCalibration) -> None:
        """Refine ``calibration`` from the samples of the last ``preroll_s`` on."""
        self.stop()
        # An aligned (still-pose) calibration gets both sensors' headings from the hinge.
        kind = AlignedHeadingRefiner if calibration.method == "aligned" else ElbowAxisRefiner
        self._refiner = kind(calibration, **self._options)
        imu_calibrated = set(getattr(self._session, "imu_calibration", {}))
        gyro = GyroSelfCalibrator(
            calibration, preroll_s=self._preroll_s, imu_calibrated=imu_calibrated
        )
        self._gyro = None if gyro.done else gyro
        accel = AccelSelfCalibrator(
            calibration, preroll_s=self._preroll_s, imu_calibrated=imu_calibrated
        )
        self._accel = None if accel.done else accel
        if accel.done:  # nothing to find: the gyro's fit against gravity need not wait
            gyro.set_accel_correction({})
        self._pending = list(self._recent)
        self.status = None
        self._timer.start()
        log.info("heading refinement from the elbow started (%d samples of pre-roll)",
                 len(self._pending))  # fmt: skip

    def stop(self) -> None:
        """Forget the running refinement (a new calibration or connection)."""
        if shiboken6.isValid(self._timer):  # the window may already be deleted at shutdown
            self._timer.stop()
        self._refiner = None
        self._gyro = None
        self._accel = None
        self._pending = []
        self._future = None  # a running batch finishes on its own; its result is dropped
        self._aligned_done = None
        self._redo = None  # a running fit finishes on its own; its result is dropped

    def close(self) -> None:
        self.stop()
        self._session.remove_listener(self._on_sample)
        self._executor.shutdown(wait=False, cancel_futures=True)

    # -- plumbing --------------------------------------------------------------------------
    def _on_sample(self, sample: ImuSample) -> None:
        """Every live sample (loop thread): keep it, nothing more. The pre-roll is kept
        while a refinement runs too: a new one (the wizard's swing calibration replacing the
        refinement of the still pose taken meanwhile) needs the rest in the pose before it."""
        if self._refiner is not None or self._gyro is not None or self._accel is not None:
            self._pending.append(sample)
        recent = self._recent
        recent.append(sample)
        while recent and recent[0].t < sample.t - self._preroll_s:
            recent.popleft()

    def _tick(self) -> None:
        fut = self._future
        if fut is not None:
            if not fut.done():
                return
            self._future = None
            self._finished(fut)
        if self._redo is not None and self._redo[0].done():
            self._redone(*self._redo)
        refiner, gyro, accel = self._refiner, self._gyro, self._accel
        if refiner is None and gyro is None and accel is None:
            if self._redo is None:
                self.stop()
            return
        if not self._pending:
            return
        batch, self._pending = self._pending, []
        self._future = self._executor.submit(self._push, refiner, gyro, accel, batch)

    def _push(
        self, refiner: ElbowAxisRefiner | None, gyro: GyroSelfCalibrator | None,
        accel: AccelSelfCalibrator | None, batch: list[ImuSample],
    ) -> tuple[RefinerStatus | None, bool, bool]:  # fmt: skip
        import time

        t0 = time.perf_counter()
        status = refiner.push_many(batch) if refiner is not None else None
        gyro_done = gyro.push_many(batch) if gyro is not None else False
        accel_done = accel.push_many(batch) if accel is not None else False
        if accel_done and accel is not None and gyro is not None and not gyro_done:
            gyro.set_accel_correction(accel.fits)  # for the fits against gravity and the elbow
            gyro_done = gyro.done
        self.busy_s_max = max(self.busy_s_max, time.perf_counter() - t0)
        return status, gyro_done, accel_done

    def _finished(self, fut: Future[tuple[RefinerStatus | None, bool, bool]]) -> None:
        try:
            status, gyro_done, accel_done = fut.result()
        except Exception as exc:  # the refinements are optional: say so, keep tracking
            log.exception("heading refinement or gyro self-calibration failed")
            self.stop()
            self.gave_up.emit(f"Heading not refined ({type(exc).__name__}: {exc}).")
            return
        gyro = self._gyro
        matrices: dict[str, Any] = {}
        if gyro_done and gyro is not None:
            self._gyro = None
            log.info("gyro self-calibration: %s", gyro.report.to_json())
            if gyro.matrices:
                matrices = dict(gyro.matrices)
                self.gyro_calibrated.emit(matrices, gyro.report.to_json())
        accel = self._accel
        if accel_done and accel is not None:
            self._accel = None
            log.info("accelerometer self-calibration: %s", accel.report.to_json())
            if accel.fits:
                self.accel_calibrated.emit(dict(accel.fits), accel.report.to_json())
        self._refiner_status(status)
        if matrices:
            self._to_corrected_gyros(matrices)

    def _refiner_status(self, status: RefinerStatus | None) -> None:
        refiner = self._refiner
        if refiner is None or status is None:
            return
        changed = self.status is None or status.message != self.status.message
        self.status = status
        if status.state == "refined" and refiner.report is not None:
            cal, report = refiner.calibration, refinement_to_json(refiner.report)
            log.info("heading refined from the elbow: %s", report)
            self._refiner = None
            if isinstance(refiner, AlignedHeadingRefiner) and not refiner.gyro_matrices:
                self._aligned_done = refiner  # fitted again once the gyros are corrected
            self.refined.emit(cal, report)
        elif status.state == "gave_up":
            log.info("heading not refined: %s", refiner.report)
            self._refiner = None
            self.gave_up.emit(f"{status.message} The {refiner.kept} is kept.")
        elif changed:
            self.status_changed.emit(status.message)

    def _to_corrected_gyros(self, matrices: dict[str, Any]) -> None:
        """The gyro matrices are known (``gyro_matrix_*`` fields): a running aligned refiner
        fits on the corrected gyros from its next attempt; one that already refined fits
        again on its samples, in the worker thread. (Called from :meth:`_finished`: no
        batch is running, so the refiner may be changed here.)"""
        by_sensor = {k.removeprefix("gyro_matrix_"): v for k, v in matrices.items()}
        running = self._refiner
        if isinstance(running, AlignedHeadingRefiner):
            running.gyro_matrices = dict(by_sensor)
            return
        done, self._aligned_done = self._aligned_done, None
        if done is not None:
            self._redo = (self._executor.submit(done.use_gyro_matrices, by_sensor), done)

    def _redone(self, fut: Future[bool], refiner: AlignedHeadingRefiner) -> None:
        self._redo = None
        try:
            again = fut.result()
        except Exception:  # optional: the refinement on the raw gyros is kept
            log.exception("the heading refinement on the corrected gyros failed")
            return
        if again and refiner.report is not None:
            report = refinement_to_json(refiner.report)
            log.info("heading refined again on the corrected gyros: %s", report)
            self.refined.emit(refiner.calibration, report)
