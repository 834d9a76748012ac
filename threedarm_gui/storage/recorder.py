"""Recording: every sample that arrives goes straight into a streaming session writer.

The recorder is fed by the sources' sink on the event-loop thread, before the display
queue (which may drop under load), so the file keeps every sample. The storage layer's
``SessionWriter`` flushes as it goes and marks the sidecar in progress, so a crash keeps
what was recorded (``threedarm_gui.storage.recover_session`` makes it readable again).
Times are re-based so the file's session clock starts near 0 at the first recorded sample.

When the file cannot be written any more (disk full, folder read-only or gone) the
recording stops by itself: ``write``/``flush``/``stop`` never raise for it; ``failure``
holds the ``RecordingStoppedError`` (its ``str()`` is the one message to show: that
recording stopped, why, and where the data is) and ``on_failure`` is called once with it.
``flush`` keeps retrying the sidecar until it is finalised. Folders are created 0700 and
the subject code never reaches the log (file names are logged as ``<subject>_DATE.csv``).
"""

from __future__ import annotations

import datetime as _dt
import logging
import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from threedarm_gui import __version__
from threedarm_gui.core.range_of_motion import Task, task_to_json
from threedarm_gui.core.samples import ImuSample
from threedarm_gui.core.segment_lengths import DEFAULT_LOWER_LENGTH_M, DEFAULT_UPPER_LENGTH_M
from threedarm_gui.storage.errors import RecordingStoppedError
from threedarm_gui.storage.private_files import private_dir
from threedarm_gui.storage.session_writer import SessionWriter
from threedarm_gui.storage.sidecar import FORMAT
from threedarm_gui.storage.subject_codes import remember_subject_code

log = logging.getLogger(__name__)


@dataclass
class RecordingMeta:
    """What the sidecar says about the recording (lengths in m, side ``right``/``left``)."""

    subject_code: str = ""
    side: str = "right"
    upper_length_m: float = DEFAULT_UPPER_LENGTH_M
    lower_length_m: float = DEFAULT_LOWER_LENGTH_M
    notes: str = ""
    devices: list[dict[str, str]] = field(default_factory=list)
    calibration: dict[str, Any] | None = None
    filter: str = "ekf"
    #: Per sensor, the IMU calibration applied while tracking (``imu_calibration_file``);
    #: the file keeps the raw readings, so replay and the commands apply it again.
    imu_calibration: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        extra = {} if not self.imu_calibration else {"imu_calibration": self.imu_calibration}
        return {
            "format": FORMAT,
            "side": self.side,
            "upper_length_m": self.upper_length_m,
            "lower_length_m": self.lower_length_m,
            "subject_code": self.subject_code,
            "devices": self.devices,
            "calibration": self.calibration,
            "filter": self.filter,
            "app": "threedarm-gui",
            "app_version": __version__,
            "notes": self.notes,
            "recorded_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            **extra,
        }


def session_filename(subject_code: str, when: _dt.datetime | None = None) -> str:
    """``SUBJECT_YYYYmmdd-HHMMSS.csv`` with anything unsafe in the code replaced."""
    when = when or _dt.datetime.now()
    code = re.sub(r"[^A-Za-z0-9_-]+", "-", subject_code.strip()) or "session"
    return f"{code}_{when:%Y%m%d-%H%M%S}.csv"


def _for_log(path: Path) -> str:
    """``path`` with the subject code of its name replaced by ``<subject>``."""
    code, sep, rest = path.name.rpartition("_")
    return str(path.with_name(f"<subject>_{rest}")) if sep and code else str(path)


class Recorder:
    """Writes one session at a time; ``write`` is the sink the sources feed."""

    def __init__(self) -> None:
        self._writer: SessionWriter | None = None
        self._path: Path | None = None
        self._t0: float | None = None
        self.counts: Counter[str] = Counter()
        self.last_t_s = 0.0
        #: When set, samples later than this (s after the first recorded one) are not written.
        self.stop_after_s: float | None = None
        #: The error that stopped the current recording by itself (None while all is well).
        self.failure: RecordingStoppedError | None = None
        #: Called once with that error (the window shows it; no dialog per sample).
        self.on_failure: Callable[[RecordingStoppedError], None] | None = None
        self._stopped: SessionWriter | None = None  # kept to finalise its sidecar
        self._tasks: dict[str, list[Task]] = {}  # by origin (see set_tasks)

    @property
    def recording(self) -> bool:
        return self._writer is not None

    @property
    def path(self) -> Path | None:
        return self._path

    def start(self, folder: Path, meta: RecordingMeta, sensors: tuple[str, ...]) -> Path:
        """Open ``folder/SUBJECT_DATE.csv`` (+ ``.json``) and start writing; returns the path."""
        if self._writer is not None:
            raise RuntimeError("already recording")
        private_dir(folder)
        remember_subject_code(meta.subject_code)  # out of the log from now on
        path = folder / session_filename(meta.subject_code)
        n = 1
        while path.exists():  # two recordings in the same second
            n += 1
            path = folder / session_filename(meta.subject_code).replace(".csv", f"-{n}.csv")
        self._writer = SessionWriter(path, meta.to_json(), sensors=sensors)
        self._path = path
        self._t0 = None
        self.counts = Counter()
        self.last_t_s = 0.0
        self.failure = None
        self._stopped = None
        self._tasks = {}
        log.info("recording to %s", _for_log(path))
        return path

    def _failed(self, exc: RecordingStoppedError) -> None:
        """The writer stopped on ``exc``: stop recording, say it once."""
        self._stopped, self._writer = self._writer, None
        self.failure = exc
        log.error(
            "recording stopped: %s (%s rows kept in %s)",
            exc.cause.strerror or exc.cause,
            exc.rows_kept,
            _for_log(exc.path),
        )
        if self.on_failure is not None:
            self.on_failure(exc)

    def write(self, sample: ImuSample) -> None:
        w = self._writer
        if w is None:
            return
        if self._t0 is None:
            self._t0 = sample.t
        t = sample.t - self._t0
        if self.stop_after_s is not None and t > self.stop_after_s:
            self.last_t_s = max(self.last_t_s, t)
            return
        try:
            w.write(ImuSample(t, sample.sensor, sample.acc, sample.gyr, sample.mag, sample.extra))
        except RecordingStoppedError as exc:
            self._failed(exc)
            return
        self.counts[sample.sensor] += 1
        self.last_t_s = max(self.last_t_s, t)

    def flush(self) -> None:
        """Push buffered rows to the file (the main window calls this twice a second, so a
        crash loses at most the last half second even when samples stop arriving)."""
        if self._writer is not None:
            try:
                self._writer.flush()
            except RecordingStoppedError as exc:
                self._failed(exc)
        elif self._stopped is not None:
            self._stopped.flush()  # finalises the sidecar once space returns

    def update_meta(self, values: dict[str, Any]) -> None:
        """Metadata learnt while recording (e.g. the calibration the tracker reaches a few
        seconds in); written to the sidecar when the recording stops."""
        if self._writer is not None:
            self._writer.meta.update(values)

    @property
    def t0_s(self) -> float | None:
        """Session time (s) of the first recorded sample, the recording's time 0 (None
        before it)."""
        return self._t0

    def set_tasks(self, origin: str, tasks: list[Task]) -> None:
        """Task marks (recording seconds) from one ``origin`` ("manual" marks, "lsl" marker
        events) replace that origin's earlier ones; the sidecar's ``tasks`` holds every
        origin's, in time order."""
        self._tasks[origin] = list(tasks)
        merged = sorted((k for ks in self._tasks.values() for k in ks), key=lambda k: k.t_start_s)
        self.update_meta({"tasks": [task_to_json(k) for k in merged]})

    def stop(self) -> Path | None:
        """Close the files (the sidecar gets counts and ``complete``); returns the path
        (also after a failure stopped the recording: the data is there), None when
        nothing was recorded."""
        w, self._writer = self._writer, None
        if w is None:
            stopped = self._stopped
            if stopped is None:
                return None
            stopped.close()  # one more try at the sidecar; never raises
            if stopped.sidecar_finalised:
                self._stopped = None
            return stopped.path
        try:
            w.close()
        except RecordingStoppedError as exc:
            self._writer = w
            self._failed(exc)
        log.info("recorded %s: %s", _for_log(self._path or Path()), dict(self.counts))
        return self._path
