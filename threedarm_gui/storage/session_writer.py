"""Write sessions: the recorder's streaming ``SessionWriter``, ``write_session`` for batch
output, and ``recover_session`` for a recording that was interrupted.

Rows are ``t`` as ``%.6f``, the sensor name, the nine values as ``%.7g`` and the extra
columns (declared at open) as ``%.10g`` (so 32-bit counters stay exact); missing extra
values are written ``nan``. Every row ends with a newline, so after a crash the only
damage is a partial last line; the sidecar says ``"recording": true`` until ``close()``
rewrites it (atomically) with ``"complete": true``, the sample counts and the end time.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core.samples import KNOWN_SENSORS, ImuSample
from threedarm_gui.storage.atomic import atomic_binary_writer
from threedarm_gui.storage.csv_format import KIND_LABEL, ColumnFormat, RowFormatter
from threedarm_gui.storage.errors import SessionFormatError
from threedarm_gui.storage.sensor_names import is_valid_sensor_name
from threedarm_gui.storage.session_reader import CORE_COLUMNS, Session, read_session
from threedarm_gui.storage.sidecar import read_sidecar, sidecar_path, write_sidecar

T_FORMAT = "%.6f"
VALUE_FORMAT = "%.7g"
EXTRA_FORMAT = "%.10g"


def _fmt(value: float, fmt: str) -> str:
    if math.isfinite(value):
        return fmt % value
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


class SessionWriter:
    """Stream samples into a new session file ``path`` with its sidecar.

    ``meta``: sidecar content (side, lengths, subject, devices…); ``sensors``: the sensor
    names that will be written (declared in the sidecar); ``extra_columns``: names of the
    extra numeric columns after the eleven core ones, filled from ``ImuSample.extra``.

    Rows are buffered and written at least every ``flush_interval_s`` seconds or
    ``flush_rows`` rows (so a concurrent reader sees them), and the file is fsynced every
    ``fsync_interval_s`` seconds. ``clock`` (s, monotonic) can be replaced in tests.
    An existing file is refused unless ``overwrite``.

    A sample whose ``t`` repeats the last one of its sensor is dropped and counted
    (``dropped_duplicates``); one whose ``t`` goes back raises ``ValueError``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: Mapping[str, Any] | None = None,
        sensors: Sequence[str] = KNOWN_SENSORS,
        extra_columns: Sequence[str] = (),
        *,
        overwrite: bool = False,
        flush_interval_s: float = 0.5,
        flush_rows: int = 500,
        fsync_interval_s: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        for s in sensors:
            if not is_valid_sensor_name(s):
                raise ValueError(f"sensor name {s!r} must be lowercase letters, digits and _")
        if len(set(sensors)) != len(sensors) or not sensors:
            raise ValueError(f"sensors {list(sensors)!r} must be distinct and not empty")
        bad = [c for c in extra_columns if c in CORE_COLUMNS or not c.isidentifier()]
        if bad or len(set(extra_columns)) != len(extra_columns):
            raise ValueError(
                f"extra columns {list(extra_columns)!r}: names must be distinct "
                "identifiers other than the core columns"
            )
        self.sensors = tuple(sensors)
        self.extra_columns = tuple(extra_columns)
        self.flush_interval_s = flush_interval_s
        self.flush_rows = flush_rows
        self.fsync_interval_s = fsync_interval_s
        self._clock = clock
        self.counts: dict[str, int] = dict.fromkeys(self.sensors, 0)
        self.dropped_duplicates = 0
        self._last_t: dict[str, float] = {}
        self._first_t: float | None = None
        self._end_t: float | None = None
        self._pending: list[str] = []
        self.meta: dict[str, Any] = {
            **(meta or {}),
            "sensors": list(self.sensors),
            "recording": True,
            "complete": False,
            "started_unix_s": round(time.time(), 3),
        }
        if self.extra_columns:
            self.meta["extra_columns"] = list(self.extra_columns)
        self._file: BinaryIO = open(self.path, "wb" if overwrite else "xb")
        try:
            header = ",".join((*CORE_COLUMNS, *self.extra_columns)) + "\n"
            self._file.write(header.encode("utf-8"))
            self._file.flush()
            write_sidecar(self.path, self.meta)
        except BaseException:
            self._file.close()
            raise
        now = clock()
        self._last_flush = now
        self._last_fsync = now
        self._formatters: dict[str, RowFormatter] = {}

    # -- writing --------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether ``close()`` has run."""
        return self._file.closed

    @property
    def rows_written(self) -> int:
        """Rows accepted so far (all sensors), buffered ones included."""
        return sum(self.counts.values())

    def _accept_t(self, sensor: str, t: float) -> bool:
        if sensor not in self.counts:
            raise ValueError(f"sensor {sensor!r} was not declared (declared: {self.sensors})")
        if not math.isfinite(t):
            raise ValueError(f"sensor {sensor}: t {t!r} is not a finite time")
        last = self._last_t.get(sensor)
        if last is not None:
            if t == last:
                self.dropped_duplicates += 1
                return False
            if t < last:
                raise ValueError(f"sensor {sensor}: t {t:.6f} s goes back from {last:.6f} s")
        self._last_t[sensor] = t
        if self._first_t is None or t < self._first_t:
            self._first_t = t
        if self._end_t is None or t > self._end_t:
            self._end_t = t
        return True

    def write(self, sample: ImuSample) -> None:
        """Append one sample (buffered; written within ``flush_interval_s``)."""
        if self.closed:
            raise ValueError(f"{self.path.name}: the writer is closed")
        if not self._accept_t(sample.sensor, sample.t):
            return
        vf = VALUE_FORMAT
        parts = [T_FORMAT % sample.t, sample.sensor]
        parts += [_fmt(v, vf) for v in (*sample.acc, *sample.gyr, *sample.mag)]
        parts += [_fmt(sample.extra.get(c, math.nan), EXTRA_FORMAT) for c in self.extra_columns]
        self._pending.append(",".join(parts) + "\n")
        self.counts[sample.sensor] += 1
        self._maybe_flush()

    def write_many(self, samples: Iterable[ImuSample]) -> None:
        """Append samples in order (same rules as ``write``)."""
        for s in samples:
            self.write(s)

    def write_arrays(
        self,
        sensor: str,
        t: ArrayLike,
        acc: ArrayLike,
        gyr: ArrayLike,
        mag: ArrayLike,
        extra: Mapping[str, ArrayLike] | None = None,
    ) -> None:
        """Append a block of one sensor's samples: ``t`` (N,) s, ``acc``/``gyr``/``mag``
        (N, 3) in m/s², rad/s, µT; ``extra`` maps extra column names to (N,) arrays.

        Formatted by the compiled formatter (fast batch path); ``t`` must be strictly
        increasing and after the sensor's last ``t``.
        """
        if self.closed:
            raise ValueError(f"{self.path.name}: the writer is closed")
        ta = np.asarray(t, dtype=np.float64).reshape(-1)
        n = ta.shape[0]
        if n == 0:
            return
        if not np.all(np.isfinite(ta)) or (n > 1 and not np.all(np.diff(ta) > 0.0)):
            raise ValueError(f"sensor {sensor}: t must be finite and strictly increasing")
        if not self._accept_t(sensor, float(ta[0])):
            raise ValueError(f"sensor {sensor}: t {ta[0]:.6f} repeats the last written t")
        self._accept_t(sensor, float(ta[-1]))
        block = np.empty((n, len(CORE_COLUMNS) + len(self.extra_columns)), dtype=np.float64)
        block[:, 0] = ta
        block[:, 1] = 0.0  # the one label: this sensor
        for j, a in enumerate((acc, gyr, mag)):
            block[:, 2 + 3 * j : 5 + 3 * j] = np.asarray(a, dtype=np.float64).reshape(n, 3)
        for j, c in enumerate(self.extra_columns):
            col = (extra or {}).get(c)
            block[:, len(CORE_COLUMNS) + j] = np.nan if col is None else np.asarray(col)
        self._flush_pending()
        self._formatter(sensor).write(self._file, block)
        self.counts[sensor] += n
        self._file.flush()
        self._maybe_fsync(self._clock())

    def _formatter(self, sensor: str) -> RowFormatter:
        if sensor not in self._formatters:
            fmts = [ColumnFormat.parse(T_FORMAT), ColumnFormat(KIND_LABEL, 0)]
            fmts += [ColumnFormat.parse(VALUE_FORMAT)] * 9
            fmts += [ColumnFormat.parse(EXTRA_FORMAT)] * len(self.extra_columns)
            self._formatters[sensor] = RowFormatter(fmts, [sensor])
        return self._formatters[sensor]

    def _maybe_flush(self) -> None:
        now = self._clock()
        if len(self._pending) >= self.flush_rows or now - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _flush_pending(self) -> None:
        if self._pending:
            self._file.write("".join(self._pending).encode("utf-8"))
            self._pending.clear()

    def _maybe_fsync(self, now: float) -> None:
        if now - self._last_fsync >= self.fsync_interval_s:
            os.fsync(self._file.fileno())
            self._last_fsync = now

    def flush(self) -> None:
        """Write buffered rows to the file now (and fsync if the interval is over)."""
        if self.closed:
            return
        self._flush_pending()
        self._file.flush()
        now = self._clock()
        self._last_flush = now
        self._maybe_fsync(now)

    def close(self) -> None:
        """Write what is buffered, fsync, close, and mark the sidecar complete."""
        if self.closed:
            return
        self._flush_pending()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self.meta.update(
            recording=False,
            complete=True,
            sample_counts=dict(self.counts),
            start_t=self._first_t,
            end_t=self._end_t,
            dropped_duplicate_t=self.dropped_duplicates,
        )
        write_sidecar(self.path, self.meta)

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Every written row is complete, so the file is valid even after an error.
        self.close()


def write_session(
    path: str | os.PathLike[str], session: Session, *, overwrite: bool = True
) -> None:
    """Write ``session`` (all its streams, rows merged in time order) with its sidecar."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists")
    names = list(session.streams)
    extra_cols = sorted({c for s in session.streams.values() for c in s.extra})
    blocks: list[NDArray[np.float64]] = []
    for k, name in enumerate(names):
        s = session.streams[name]
        b = np.empty((len(s), len(CORE_COLUMNS) + len(extra_cols)), dtype=np.float64)
        b[:, 0] = s.t
        b[:, 1] = k
        b[:, 2:5] = s.acc
        b[:, 5:8] = s.gyr
        b[:, 8:11] = s.mag
        for j, c in enumerate(extra_cols):
            b[:, len(CORE_COLUMNS) + j] = s.extra.get(c, np.full(len(s), np.nan))
        blocks.append(b)
    rows = np.concatenate(blocks) if blocks else np.empty((0, len(CORE_COLUMNS)))
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    fmts = [ColumnFormat.parse(T_FORMAT), ColumnFormat(KIND_LABEL, 0)]
    fmts += [ColumnFormat.parse(VALUE_FORMAT)] * 9 + [ColumnFormat.parse(EXTRA_FORMAT)] * len(
        extra_cols
    )
    with atomic_binary_writer(path) as f:
        f.write((",".join((*CORE_COLUMNS, *extra_cols)) + "\n").encode("utf-8"))
        RowFormatter(fmts, names).write(f, rows)
    meta = {k: v for k, v in session.meta.items() if k != "recording"}
    meta.update(
        sensors=names,
        complete=True,
        sample_counts={n: len(s) for n, s in session.streams.items()},
    )
    write_sidecar(path, meta)


@dataclass(slots=True)
class RecoveryReport:
    """What ``recover_session`` did to make an interrupted recording readable."""

    path: Path
    sample_counts: dict[str, int]
    dropped_bytes: int  #: size of the partial last line that was cut off
    dropped_text: str  #: that partial line (for the log)
    sidecar_fixed: bool  #: the sidecar was marked complete (or created)
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """One line for the user."""
        counts = ", ".join(f"{k} {v}" for k, v in self.sample_counts.items())
        cut = (
            f"; cut a partial last line of {self.dropped_bytes} bytes" if self.dropped_bytes else ""
        )
        return f"{self.path.name}: recovered {counts} samples{cut}"


def recover_session(path: str | os.PathLike[str]) -> RecoveryReport:
    """Make an interrupted recording readable again and report what was recovered.

    Cuts a partial last line (the writer ends every row with a newline), removes a stale
    sidecar temporary, reads the result and rewrites the sidecar with ``"complete": true``,
    ``"recovered": true``, the sample counts and the end time. A file with no complete
    header line cannot be recovered (``SessionFormatError``).
    """
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        tail_start = max(0, size - 65536)
        f.seek(tail_start)
        tail = f.read()
        cut = tail.rfind(b"\n")
        while cut < 0 and tail_start > 0:  # a very long partial line: look further back
            tail_start = max(0, tail_start - 65536)
            f.seek(tail_start)
            tail = f.read()
            cut = tail.rfind(b"\n")
    if cut < 0:
        raise SessionFormatError(path, 1, "no complete header line: nothing to recover")
    keep = tail_start + cut + 1
    dropped = tail[cut + 1 :]
    if keep < size:
        with open(path, "r+b") as f:
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())
    stale = sidecar_path(path).with_name(sidecar_path(path).name + ".tmp")
    stale.unlink(missing_ok=True)
    meta = read_sidecar(path)
    fixed = not meta or bool(meta.get("recording")) or not meta.get("complete")
    session = read_session(path, unit_checks=False)
    counts = {n: len(s) for n, s in session.streams.items()}
    if fixed:
        end_t = max((float(s.t[-1]) for s in session.streams.values()), default=None)
        meta.update(
            recording=False,
            complete=True,
            recovered=True,
            sample_counts=counts,
            end_t=end_t,
        )
        write_sidecar(path, meta)
    warnings = [w for w in session.warnings if "still in progress" not in w]
    return RecoveryReport(
        path=path,
        sample_counts=counts,
        dropped_bytes=len(dropped),
        dropped_text=dropped.decode("utf-8", "replace"),
        sidecar_fixed=fixed,
        warnings=warnings,
    )
