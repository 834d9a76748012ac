"""Read and validate a raw session ``NAME.csv`` (+ ``NAME.json``) — docs/session-format.md.

One compiled pass (``csv_parse.parse_rows``) parses the whole file (a large one through a
memory map, in two halves at once and in chunks whose pages are let go once parsed); line
numbers are worked out only when something is wrong. What happens with each kind of problem:

Refused (``SessionFormatError``, a ``ValueError`` whose ``str()`` is
``NAME.csv:LINE: reason``):

* an empty file, a header that does not start ``t,sensor,ax,ay,az,gx,gy,gz,mx,my,mz``
  (the message names the first missing or renamed column), duplicate header names;
* a row with another number of fields than the header (except a truncated last line);
* a core field (``t`` or a sensor value) that is not a number (except in a truncated
  last line): ``NAME.csv:123: column gz: 'abc' is not a number``;
* a sensor name that is neither ``upper``/``lower``, a registered extension
  (``sensor_names``) nor declared in the sidecar's ``sensors``; the message lists them;
* ``t`` going backwards within a sensor (both lines are named);
* a file with no data rows; an invalid sidecar (see ``sidecar``).

Read, with a warning in ``Session.warnings`` and a count in ``Session.skipped``:

* rows whose ``t`` or sensor values are NaN, ±inf or empty: skipped;
* rows that repeat the previous ``t`` of their sensor (a re-sent packet): skipped;
* a last line without its newline that is incomplete (too few fields, a cut number or
  name) — a crashed recording: dropped, all complete rows kept. An unterminated last
  line that is complete is kept, except when the sidecar says the recording is still in
  progress (then it may be cut inside a number and is dropped);
* blank lines: skipped; extra-column values that are not numbers: read as NaN (an extra
  column that holds no number at all is left out of ``extra``);
* a sidecar still marked ``"recording": true`` without ``"complete": true``;
* extension sensor names; a sensor that the sidecar declares but that has no rows;
* unit checks (``unit_checks``): accelerometer in g, gyroscope in °/s, magnetometer in
  gauss/mT/nT/mG, saturated channels, samples beyond any sensor's range, a gyroscope
  exactly 0 throughout, ``t`` in milliseconds, an accelerometer reading −g at rest when
  the sidecar says ``"mounting": "aligned"``;
* CR-only line ends (read as line breaks). Spaces around fields and a UTF-8 byte order
  mark are accepted silently; fields separated by ``;`` or tabs and UTF-16 text are
  refused with that reason.

``strict=True`` refuses instead of warning: every one of the warnings above raises.
"""

from __future__ import annotations

import mmap
import os
import re
import threading
from dataclasses import dataclass, field
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.row_blocks import row_blocks
from threedarm_gui.core.samples import KNOWN_SENSORS, SensorStream
from threedarm_gui.storage import csv_parse
from threedarm_gui.storage.errors import SessionFormatError
from threedarm_gui.storage.sensor_names import extension_sensors
from threedarm_gui.storage.sidecar import read_sidecar
from threedarm_gui.storage.unit_checks import check_units

#: A file's contents: its bytes, or a read-only map of a large file (``_file_bytes``).
FileBytes = bytes | mmap.mmap

#: The eleven columns every session file starts with, in this order.
CORE_COLUMNS: tuple[str, ...] = (
    "t",
    "sensor",
    "ax",
    "ay",
    "az",
    "gx",
    "gy",
    "gz",
    "mx",
    "my",
    "mz",
)
#: Fields 0 and 2..10 are the core numbers (t and the nine sensor values).
_N_CORE = len(CORE_COLUMNS) - 1


@dataclass(slots=True)
class SkippedRows:
    """Rows of the file that were not read into streams, by reason."""

    nonfinite: int = 0  #: NaN, ±inf or empty t or sensor value
    duplicate_t: int = 0  #: repeated the previous t of their sensor
    truncated: int = 0  #: an incomplete last line (0 or 1)
    blank: int = 0  #: empty lines

    @property
    def total(self) -> int:
        """All skipped rows (blank lines included)."""
        return self.nonfinite + self.duplicate_t + self.truncated + self.blank


@dataclass(slots=True)
class Session:
    """A loaded session: ``streams`` by sensor name, sidecar ``meta`` ({} when absent).

    Each ``SensorStream`` has ``t`` (N,) s strictly increasing, ``acc`` (N, 3) m/s²,
    ``gyr`` (N, 3) rad/s, ``mag`` (N, 3) µT and ``extra`` with the extra columns (N,).
    ``columns`` is the file's header; ``warnings`` what was accepted but suspicious.
    """

    path: Path
    streams: dict[str, SensorStream]
    meta: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    skipped: SkippedRows = field(default_factory=SkippedRows)
    columns: tuple[str, ...] = CORE_COLUMNS

    @property
    def extra_columns(self) -> tuple[str, ...]:
        """Names of the columns after the eleven core ones."""
        return self.columns[len(CORE_COLUMNS) :]

    def stream(self, sensor: str) -> SensorStream:
        """The stream of ``sensor``; ``SessionFormatError`` naming those present if none."""
        if sensor not in self.streams:
            present = ", ".join(self.streams) or "none"
            raise SessionFormatError(
                self.path, None, f"no rows for sensor {sensor!r} (sensors present: {present})"
            )
        return self.streams[sensor]


class _Problems:
    """Collects warnings, or raises at the first one in strict mode."""

    def __init__(self, path: Path, strict: bool) -> None:
        self.path = path
        self.strict = strict
        self.warnings: list[str] = []

    def warn(self, line: int | None, reason: str) -> None:
        if self.strict:
            raise SessionFormatError(self.path, line, reason + " (strict mode)")
        where = self.path.name if line is None else f"{self.path.name}:{line}"
        self.warnings.append(f"{where}: {reason}")


def _line_of(buf: NDArray[np.uint8], offset: int) -> int:
    """1-based line number of the line containing byte ``offset``."""
    return int(csv_parse.count_newlines(buf[:offset])) + 1


def _parse_header(path: Path, data: FileBytes) -> tuple[tuple[str, ...], int]:
    """The header's column names and the byte offset of the first data line."""
    end = data.find(b"\n")
    header_end = len(data) if end < 0 else end
    raw = data[:header_end]
    if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark from spreadsheet tools
        raw = raw[3:]
    try:
        text = raw.decode("utf-8").rstrip("\r")
    except UnicodeDecodeError:
        raise SessionFormatError(path, 1, "the header is not UTF-8 text") from None
    names = tuple(c.strip() for c in text.split(","))
    expected = ",".join(CORE_COLUMNS)
    for i, want in enumerate(CORE_COLUMNS):
        if i >= len(names):
            missing = ",".join(CORE_COLUMNS[i:])
            raise SessionFormatError(
                path, 1, f"header has {len(names)} columns, missing {missing} (need {expected})"
            )
        if names[i] != want:
            sep = next((c for c in (";", "\t", "|") if c in text), None)
            if len(names) == 1 and sep is not None:
                reason = (
                    f"fields are separated by {sep!r}, the format needs commas "
                    "(and a point as the decimal mark)"
                )
            elif i == 0 and not names[0].isidentifier():
                reason = f"no header line (found {text[:40]!r}; need {expected})"
            else:
                reason = f"header column {i + 1} is {names[i]!r}, expected {want!r}"
                reason += f" (header must start {expected})"
            raise SessionFormatError(path, 1, reason)
    seen: set[str] = set()
    for name in names:
        if not name:
            raise SessionFormatError(path, 1, "header has an empty column name")
        if name in seen:
            raise SessionFormatError(path, 1, f"header names column {name!r} twice")
        seen.add(name)
    return names, (header_end + 1 if end >= 0 else len(data))


def _normalise_line_ends(path: Path, data: FileBytes, problems: _Problems) -> FileBytes:
    """``data`` with CR-only line ends (classic Mac) turned into newlines; refuse UTF-16."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in data[:64]:
        raise SessionFormatError(path, 1, "the file is UTF-16 (or binary) text; save it as UTF-8")
    first_nl = data.find(b"\n")
    head = data[: first_nl if first_nl >= 0 else len(data)]
    if b"\r" in head.rstrip(b"\r"):
        problems.warn(None, "CR-only line ends (classic Mac) read as line breaks")
        return bytes(data).replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return data


def _names_table(names: list[str]) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    encoded = [n.encode("utf-8") for n in names]
    blob = np.frombuffer(b"".join(encoded), dtype=np.uint8).copy()
    offsets = np.cumsum([0, *(len(e) for e in encoded)], dtype=np.int64)
    return blob, offsets


def _field_text(data: FileBytes, start: int) -> str:
    """The text of the field starting at byte ``start`` (for messages)."""
    end = start
    while end < len(data) and data[end] not in b",\n":
        end += 1
    return data[start:end].decode("utf-8", "replace").strip()


def _reparse_exact(
    data: FileBytes, start: int, n_fields: int, row_vals: NDArray[np.float64]
) -> bool:
    """Re-parse the numbers of one row with Python's exact ``float``; False if non-finite."""
    end = data.find(b"\n", start)
    fields = data[start : len(data) if end < 0 else end].split(b",")
    finite = True
    for f in range(n_fields):
        if f == 1:
            continue
        col = 0 if f == 0 else f - 1
        try:
            v = float(fields[f])
        except ValueError:
            v = float("nan")  # only extra columns can get here: the fast pass checked core
        row_vals[col] = v
        if f <= _N_CORE and not np.isfinite(v):
            finite = False
    return finite


def read_session(
    path: str | os.PathLike[str], *, strict: bool = False, unit_checks: bool = True
) -> Session:
    """Read, validate and split by sensor the session file ``path`` (see module doc).

    ``strict``: refuse anything suspicious instead of warning. ``unit_checks``: run the
    plausibility checks of units and saturation (on by default; cheap).
    """
    path = Path(path)
    problems = _Problems(path, strict)
    meta_warnings: list[str] = []
    meta = read_sidecar(path, meta_warnings)
    for w in meta_warnings:
        problems.warn(None, w.split(": ", 1)[-1])
    in_progress = bool(meta.get("recording")) and not meta.get("complete")
    if in_progress:
        problems.warn(
            None,
            "the sidecar says the recording is still in progress (crashed, or still "
            "recording?); recover_session() repairs a crashed one",
        )
    data = _file_bytes(path)
    if re.match(rb"\s*\Z", data):  # (no copy of a large file, unlike strip())
        raise SessionFormatError(path, None, "file is empty (no header line)")
    data = _normalise_line_ends(path, data, problems)
    columns, pos = _parse_header(path, data)
    n_fields = len(columns)
    buf = np.frombuffer(data, dtype=np.uint8)
    split = _split_point(data, pos)
    if split is None:
        capacity = int(csv_parse.count_newlines(buf[pos:])) + 1
    else:
        first_lines = _count_newlines(data, buf, pos, split)
        capacity = first_lines + _count_newlines(data, buf, split, len(buf)) + 1

    declared = [s for s in meta.get("sensors", []) if s not in KNOWN_SENSORS]
    names = list(KNOWN_SENSORS) + declared
    vals = np.empty((capacity, n_fields - 1), dtype=np.float64)
    codes = np.empty(capacity, dtype=np.int16)
    starts = np.empty(capacity, dtype=np.int64)
    flags = np.empty(capacity, dtype=np.uint8)
    skipped = SkippedRows()
    row = 0
    halves = None
    if split is not None:
        blob, offsets = _names_table(names)
        halves = _parse_halves(data, buf, pos, split, first_lines, blob, offsets, vals, codes,
                               starts, flags)  # fmt: skip
        if halves is not None:  # else: a problem somewhere, found and named by the scan below
            row, skipped.blank = halves
    while halves is None:
        blob, offsets = _names_table(names)
        status, pos, row, blank, ls, detail, fs = csv_parse.parse_rows(
            buf, pos, row, _N_CORE, blob, offsets, vals, codes, starts, flags
        )
        skipped.blank += blank
        if status == csv_parse.DONE:
            break
        last_unterminated = data.find(b"\n", ls) < 0
        line = _line_of(buf, ls)
        if status == csv_parse.UNKNOWN_SENSOR:
            name = _field_text(data, fs)
            if name in extension_sensors() and not last_unterminated:
                problems.warn(line, f"extension sensor {name!r}: tools may ignore its rows")
                names.append(name)
                pos = ls
                continue
            reason = f"unknown sensor {name!r} (known: {', '.join(KNOWN_SENSORS)}"
            reason += f"; extensions: {', '.join(extension_sensors())})"
        elif status == csv_parse.NOT_A_NUMBER:
            reason = f"column {columns[detail]}: {_field_text(data, fs)!r} is not a number"
        else:
            reason = f"{detail} fields, the header has {n_fields}"
        if last_unterminated and not (status == csv_parse.FIELD_COUNT and detail > n_fields):
            problems.warn(line, f"truncated last line dropped ({reason})")
            skipped.truncated = 1
            break
        raise SessionFormatError(path, line, reason)

    if in_progress and row > 0 and data[-1:] != b"\n" and starts[row - 1] == _last_line_start(data):
        problems.warn(_line_of(buf, int(starts[row - 1])), "unterminated last line dropped")
        skipped.truncated = 1
        row -= 1
    if row == 0:
        raise SessionFormatError(path, 2, "no data rows (only a header)")
    vals = vals[:row]
    codes = codes[:row]
    starts = starts[:row]
    flags = flags[:row]

    for r in np.flatnonzero(flags & csv_parse.FLAG_INEXACT):
        if not _reparse_exact(data, int(starts[r]), n_fields, vals[r]):
            flags[r] |= csv_parse.FLAG_NONFINITE
    keep = (flags & csv_parse.FLAG_NONFINITE) == 0
    skipped.nonfinite = int(row - np.count_nonzero(keep))
    if skipped.nonfinite:
        first = _line_of(buf, int(starts[np.argmin(keep)]))
        problems.warn(
            first, f"skipped {skipped.nonfinite} rows with NaN, inf or empty values (first here)"
        )
    n_extra_bad = int(np.count_nonzero(flags & csv_parse.FLAG_EXTRA_BAD))
    if n_extra_bad:
        first = _line_of(buf, int(starts[np.argmax(flags & csv_parse.FLAG_EXTRA_BAD)]))
        problems.warn(
            first, f"{n_extra_bad} rows have extra-column values that are not numbers (NaN)"
        )

    extra_names = columns[len(CORE_COLUMNS) :]
    # First each sensor's rows and what its times say, with line numbers (which need the
    # file's bytes); then the bytes are let go before the streams are gathered, so the file,
    # the parsed block and the streams are never all in memory at once. What was found is
    # reported sensor by sensor, in the same order as it would be found in one pass.
    plans: list[tuple[str, NDArray[np.int64] | None, list[tuple[bool, int | None, str]]]] = []
    for k, name in enumerate(names):
        events: list[tuple[bool, int | None, str]] = []  # (is an error, line, message)
        plans.append((name, None, events))
        idx = np.flatnonzero((codes == k) & keep)
        if idx.size == 0:
            if name in meta.get("sensors", []):
                events.append(
                    (False, None, f"sensor {name!r} is declared in the sidecar but has no rows")
                )
            continue
        i, dup = _time_steps(vals[:, 0], idx)
        if i >= 0:
            t_i, t_next = vals[idx[i], 0], vals[idx[i + 1], 0]
            events.append((
                True,
                _line_of(buf, int(starts[idx[i + 1]])),
                f"t goes back from {t_i:.6f} to {t_next:.6f} for sensor {name!r} "
                f"(after line {_line_of(buf, int(starts[idx[i]]))})",
            ))  # fmt: skip
            break
        if dup.size:
            skipped.duplicate_t += int(dup.size)
            events.append((
                False,
                _line_of(buf, int(starts[idx[dup[0] + 1]])),
                f"sensor {name!r}: skipped {dup.size} rows repeating the previous t (first here)",
            ))  # fmt: skip
            unique = np.ones(idx.size, dtype=bool)
            unique[dup + 1] = False
            idx = idx[unique]
        plans[-1] = (name, idx, events)
    del buf, data

    aligned = meta.get("mounting") == "aligned"
    if any(is_error for _, _, events in plans for is_error, _, _ in events):
        for _, _, events in plans:  # what came before the error, then the error
            for is_error, at, message in events:
                if is_error:
                    raise SessionFormatError(path, at, message)
                problems.warn(at, message)
    del codes, starts, flags, keep  # (only the parsed values are needed from here on)

    def checks(name: str, stream: SensorStream) -> list[str]:
        return check_units(name, stream, aligned=aligned) if unit_checks else []

    # A large file's sensors are gathered two at once (two threads: the gather is compiled
    # without the GIL); the parsed block is let go before the checks. The checks run here:
    # in worker threads, glibc kept their freed temporaries in the threads' arenas (40 MB
    # more for the rest of an 8-hour session). What they find is reported sensor by
    # sensor, in the order of one pass.
    todo = {name: rows for name, rows, _ in plans if rows is not None}
    if len(todo) > 1 and _parallel(row):
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="session-reader") as pool:
            views = pool.map(_stream_of, repeat(vals), todo.values(), repeat(extra_names))
            streams = dict(zip(todo, views, strict=True))
    else:
        streams = {name: _stream_of(vals, rows, extra_names) for name, rows in todo.items()}
    del vals
    found = {name: checks(name, stream) for name, stream in streams.items()}
    for name, _, events in plans:
        for _, at, message in events:
            problems.warn(at, message)
        for w in found.get(name, []):
            problems.warn(None, w)
    return Session(
        path=path,
        streams=streams,
        meta=meta,
        warnings=problems.warnings,
        skipped=skipped,
        columns=columns,
    )


def _time_steps(
    t_col: NDArray[np.float64], idx: NDArray[np.int64]
) -> tuple[int, NDArray[np.int64]]:
    """Of the times ``t = t_col[idx]``: the first ``i`` where ``t[i + 1] < t[i]`` (-1 if
    none; then nothing else is returned) and every ``i`` where ``t[i + 1] == t[i]``.

    Worked out in blocks of rows: this runs while the file's bytes are still in memory
    (the read's peak), so no full-length time or step arrays are made beside them.
    """
    repeats: list[NDArray[np.int64]] = []
    for b in row_blocks(max(idx.size - 1, 0)):  # b: positions i of the steps t[i + 1] - t[i]
        dt = np.diff(t_col[idx[b.start : b.stop + 1]])
        back = np.flatnonzero(dt < 0.0)
        if back.size:
            return b.start + int(back[0]), np.zeros(0, dtype=np.int64)
        same = np.flatnonzero(dt == 0.0)
        if same.size:
            repeats.append(same + b.start)
    return -1, np.concatenate(repeats) if repeats else np.zeros(0, dtype=np.int64)


def _stream_of(
    vals: NDArray[np.float64], rows: NDArray[np.int64], extra_names: tuple[str, ...]
) -> SensorStream:
    """Rows ``rows`` of the parsed block as a stream; extra columns all NaN left out."""
    t, acc, gyr, mag, extra_block = _gather(vals, rows, len(extra_names))
    extra = {
        col: extra_block[j]
        for j, col in enumerate(extra_names)
        if not np.all(np.isnan(extra_block[j]))
    }
    return SensorStream(t=t, acc=acc, gyr=gyr, mag=mag, extra=extra)


def _gather(
    vals: NDArray[np.float64], idx: NDArray[np.int64], n_extra: int
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """Rows ``idx`` of the parsed block as contiguous t, acc, gyr, mag and extra arrays."""
    n = idx.shape[0]
    t = np.empty(n)
    acc = np.empty((n, 3))
    gyr = np.empty((n, 3))
    mag = np.empty((n, 3))
    extra = np.empty((n_extra, n))
    csv_parse.gather_stream(vals, idx, t, acc, gyr, mag, extra)
    return t, acc, gyr, mag, extra


#: Bodies of at least this many bytes are parsed in two halves at once (two threads: the
#: compiled scan releases the GIL); about 45 minutes of two sensors at 50 Hz.
PARALLEL_MIN_BYTES = 32 << 20
#: Whether large bodies may be parsed in two threads; a process pool that already keeps
#: every core busy (``threedarm batch --jobs N``) turns it off in its workers.
parallel_parse = True
#: Files of at least this many rows gather and check their sensors in two threads (about
#: as many rows as ``PARALLEL_MIN_BYTES`` holds).
PARALLEL_MIN_ROWS = 300_000


#: Large files are read through a read-only memory map, parsed in chunks of this many
#: bytes, and each chunk's pages let go of once parsed: the file's bytes are never all in
#: memory at once (an 8-hour session is 650 MB of text; its parsed rows 500 MB).
CHUNK_BYTES = 16 << 20


def _file_bytes(path: Path) -> FileBytes:
    """The file's contents: a read-only map for large files (``PARALLEL_MIN_BYTES`` on, the
    ones parsed in chunks), the bytes themselves for small ones."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size == 0 or size < PARALLEL_MIN_BYTES or not hasattr(mmap, "MADV_DONTNEED"):
            return f.read()
        # A recording still being written only grows: the mapped part stays readable. (A
        # file cut shorter while mapped would fault on the cut pages; recover_session
        # cuts only a partial last line, and before its own read.)
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def _release(data: FileBytes, start: int, end: int) -> None:
    """Let the mapped pages of bytes ``start:end`` go (read back from the file if touched
    again, e.g. for a message's line number); nothing for plain bytes."""
    if isinstance(data, mmap.mmap):
        page = mmap.PAGESIZE
        # Whole pages, the first one rounded down: its head was parsed before (or is the
        # other half's tail, which then reads it back); dropping a page twice is harmless.
        a, b = start // page * page, end // page * page
        if b > a:
            data.madvise(mmap.MADV_DONTNEED, a, b - a)


def _chunk_end(data: FileBytes, start: int, end: int) -> int:
    """Just after the first newline ``CHUNK_BYTES`` past ``start`` (``end`` if none before)."""
    if end - start <= CHUNK_BYTES:
        return end
    nl = data.find(b"\n", start + CHUNK_BYTES, end)
    return end if nl < 0 else nl + 1


def _count_newlines(data: FileBytes, buf: NDArray[np.uint8], start: int, end: int) -> int:
    """``\\n`` bytes in ``buf[start:end]``, counted chunk by chunk (each let go of)."""
    n = 0
    while start < end:
        stop = _chunk_end(data, start, end)
        n += int(csv_parse.count_newlines(buf[start:stop]))
        _release(data, start, stop)
        start = stop
    return n


def _split_point(data: FileBytes, pos: int) -> int | None:
    """Where the second half of the body starting at ``pos`` begins (just after a newline
    near its middle), or None to parse it in one piece (small, or one CPU)."""
    if not parallel_parse or len(data) - pos < PARALLEL_MIN_BYTES or (os.cpu_count() or 1) < 2:
        return None
    nl = data.find(b"\n", pos + (len(data) - pos) // 2)
    return nl + 1 if 0 <= nl < len(data) - 1 else None


def _parallel(rows: int) -> bool:
    """Whether the per-sensor work after the parse of ``rows`` rows runs in two threads
    (as the parse: large files, two CPUs, not turned off by ``parallel_parse``)."""
    return parallel_parse and rows >= PARALLEL_MIN_ROWS and (os.cpu_count() or 1) >= 2


def _parse_halves(
    data: FileBytes,
    buf: NDArray[np.uint8],
    pos: int,
    split: int,
    first_lines: int,
    blob: NDArray[np.uint8],
    offsets: NDArray[np.int64],
    vals: NDArray[np.float64],
    codes: NDArray[np.int16],
    starts: NDArray[np.int64],
    flags: NDArray[np.uint8],
) -> tuple[int, int] | None:
    """Parse ``buf[pos:split]`` and ``buf[split:]`` at once, the second half into rows from
    ``first_lines`` (the most rows the first half can hold) then moved up behind the first.

    Returns ``(rows, blank lines)``, or None when either half stopped at a problem (the
    caller then scans the whole body in one piece, which finds and names it, as always).
    """
    results: dict[int, tuple[int, int, int, int, int, int, int]] = {}

    def parse(start: int, end: int, row: int) -> tuple[int, int, int, int, int, int, int]:
        blank = 0
        while True:  # in chunks, each let go of once parsed (a mapped file: see _file_bytes)
            stop = _chunk_end(data, start, end)
            began = start
            status, start, row, b, *rest = csv_parse.parse_rows(
                buf[:stop], start, row, _N_CORE, blob, offsets, vals, codes, starts, flags
            )
            blank += b
            _release(data, began, start)
            if status != csv_parse.DONE or stop >= end:
                return (status, start, row, blank, *rest)  # type: ignore[return-value]

    def second() -> None:
        results[1] = parse(split, len(buf), first_lines)

    worker = threading.Thread(target=second, name="session-reader")
    worker.start()
    results[0] = parse(pos, split, 0)
    worker.join()
    if 1 not in results:  # the thread failed (it printed why): scan in one piece instead
        return None
    (st0, _, rows0, blank0, *_), (st1, _, end1, blank1, *_) = results[0], results[1]
    if st0 != csv_parse.DONE or st1 != csv_parse.DONE:
        return None
    if rows0 < first_lines:  # blank lines in the first half: close the gap
        k = end1 - first_lines
        for a in (vals, codes, starts, flags):
            a[rows0 : rows0 + k] = a[first_lines:end1].copy()
    return rows0 + end1 - first_lines, blank0 + blank1


def _last_line_start(data: FileBytes) -> int:
    """Byte offset where the last line of ``data`` starts."""
    return data.rfind(b"\n") + 1
