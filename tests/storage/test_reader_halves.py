"""Large bodies are parsed in two halves at once, from a memory map in chunks, and their
sensors gathered and checked two at once: the session read is the same as the one-piece
scan's, with blank lines, skipped rows, extra columns, warnings and errors anywhere."""

from __future__ import annotations

import mmap
from pathlib import Path

import numpy as np
import pytest

from threedarm_gui.storage import session_reader as sr
from threedarm_gui.storage.errors import SessionFormatError

from .conftest import HEADER, WriteCsv, good_lines, row


def _read_both(path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[sr.Session, sr.Session]:
    monkeypatch.setattr(sr, "PARALLEL_MIN_BYTES", 1 << 60)
    one = sr.read_session(path)
    _large(monkeypatch)
    calls = []
    real = sr._parse_halves
    monkeypatch.setattr(sr, "_parse_halves", lambda *a: calls.append(a[0]) or real(*a))
    two = sr.read_session(path)
    assert calls, "the two-half parse did not run"
    assert isinstance(calls[0], mmap.mmap), "the file was not mapped"
    return one, two


def _large(monkeypatch: pytest.MonkeyPatch) -> None:
    """Read any file as a large one: mapped, in two halves of many chunks, its sensors
    gathered and checked in two threads."""
    monkeypatch.setattr(sr, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setattr(sr, "PARALLEL_MIN_ROWS", 0)
    monkeypatch.setattr(sr, "CHUNK_BYTES", 700)  # a few lines: chunk ends everywhere


def _assert_same(a: sr.Session, b: sr.Session) -> None:
    assert a.warnings == b.warnings
    assert a.skipped == b.skipped
    assert a.streams.keys() == b.streams.keys()
    for name in a.streams:
        sa, sb = a.streams[name], b.streams[name]
        for f in ("t", "acc", "gyr", "mag"):
            np.testing.assert_array_equal(getattr(sa, f), getattr(sb, f))
        assert sa.extra.keys() == sb.extra.keys()
        for k in sa.extra:
            np.testing.assert_array_equal(sa.extra[k], sb.extra[k])


def test_clean_file_reads_the_same(write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_csv(good_lines(400))
    _assert_same(*_read_both(path, monkeypatch))


def test_blank_lines_skipped_rows_and_extras_read_the_same(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch
) -> None:
    lines = [row(i * 0.02 + k * 0.003, s, extra=(i,)) for i in range(300)
             for k, s in enumerate(("upper", "lower"))]  # fmt: skip
    lines[10:10] = ["", "", ""]  # blank lines in the first half leave a gap to close
    lines[40] = lines[40].replace(",0.1,", ",nan,", 1)
    lines[500] = lines[500].rsplit(",", 1)[0] + ",x"  # an extra cell that is no number
    lines[-20] = ""
    path = write_csv(lines, header=HEADER + ",seq")
    one, two = _read_both(path, monkeypatch)
    assert one.skipped is not None and one.skipped.blank == 4 and one.skipped.nonfinite == 1
    _assert_same(one, two)


@pytest.mark.parametrize("where", [15, 550])
def test_an_error_in_either_half_is_named_as_by_the_one_piece_scan(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch, where: int
) -> None:
    lines = good_lines(300)
    lines[where] = lines[where].replace("upper", "elbow").replace("lower", "elbow")
    path = write_csv(lines)
    messages = []
    for large in (False, True):
        if large:
            _large(monkeypatch)
        else:
            monkeypatch.setattr(sr, "PARALLEL_MIN_BYTES", 1 << 60)
        with pytest.raises(SessionFormatError) as err:
            sr.read_session(path)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert messages[0].startswith(f"s.csv:{where + 2}: unknown sensor")


def test_a_truncated_last_line_is_dropped_as_before(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch
) -> None:
    lines = good_lines(300)
    lines.append("12.0,upper,0.1,0.2")
    path = write_csv(lines, end="")
    _assert_same(*_read_both(path, monkeypatch))


def test_unit_warnings_and_time_errors_as_by_the_one_piece_read(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both sensors' unit warnings come in the same order from the two threads; a time
    going back in the second sensor is named with its line (read back from the map)."""
    lines = [
        row(i * 0.02 + k * 0.003, s, gyr=(60.0, 0.0, 0.0))
        for i in range(300)
        for k, s in enumerate(("upper", "lower"))
    ]  # fmt: skip (°/s: both warned)
    path = write_csv(lines)
    one, two = _read_both(path, monkeypatch)
    assert len([w for w in one.warnings if "looks like °/s" in w]) == 2
    _assert_same(one, two)
    lines[401] = row(0.5, "lower")
    path = write_csv(lines)
    messages = []
    for large in (False, True):
        if large:
            _large(monkeypatch)
        with pytest.raises(SessionFormatError) as err:
            sr.read_session(path)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert messages[0].startswith("s.csv:403: t goes back")


def test_an_empty_file_is_refused_when_mapped_too(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_csv([], header=None)
    _large(monkeypatch)
    with pytest.raises(SessionFormatError, match="empty"):
        sr.read_session(path)
