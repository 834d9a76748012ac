"""Every validation case of read_session: refused, skipped with a warning, or strict."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.storage.conftest import HEADER, WriteCsv, good_lines, row
from threedarm_gui.storage import SessionFormatError, read_session, register_extension_sensor


def refused(path: Path, **kw: object) -> SessionFormatError:
    with pytest.raises(SessionFormatError) as info:
        read_session(path, **kw)  # type: ignore[arg-type]
    return info.value


def test_good_file_loads_into_streams(write_csv: WriteCsv) -> None:
    s = read_session(write_csv(good_lines(20)))
    assert set(s.streams) == {"upper", "lower"}
    up = s.stream("upper")
    assert len(up) == 20 and up.acc.shape == (20, 3) and up.gyr.shape == (20, 3)
    np.testing.assert_allclose(up.t, np.arange(20) * 0.02)
    np.testing.assert_array_equal(up.acc[0], [0.1, -0.2, 9.8])
    np.testing.assert_array_equal(up.mag[:, 2], -40.0)
    assert s.warnings == [] and s.skipped.total == 0 and s.meta == {}


def test_error_message_names_file_line_and_column(write_csv: WriteCsv) -> None:
    lines = good_lines(5)
    lines[3] = lines[3].replace("-0.01,21", "abc,21")
    err = refused(write_csv(lines))
    assert str(err) == "s.csv:5: column gz: 'abc' is not a number"
    assert isinstance(err, ValueError) and err.line == 5 and err.path.name == "s.csv"


def test_empty_file_and_header_only(write_csv: WriteCsv) -> None:
    assert "file is empty" in str(refused(write_csv([], header=None)))
    err = refused(write_csv([]))
    assert "no data rows" in str(err) and err.line == 2


def test_missing_or_renamed_header_columns(write_csv: WriteCsv) -> None:
    err = refused(write_csv(good_lines(2), header=HEADER.replace("gx", "gyro_x")))
    assert str(err).startswith("s.csv:1: header column 6 is 'gyro_x', expected 'gx'")
    err = refused(write_csv(good_lines(2), header="t,sensor,ax,ay,az,gx,gy,gz"))
    assert "missing mx,my,mz" in str(err)
    err = refused(write_csv(good_lines(2), header=None))
    assert "no header line" in str(err)
    err = refused(write_csv(good_lines(2), header=HEADER + ",seq,seq"))
    assert "twice" in str(err)


def test_wrong_field_count(write_csv: WriteCsv) -> None:
    lines = good_lines(5)
    lines[2] = lines[2].rsplit(",", 1)[0]
    err = refused(write_csv(lines))
    assert str(err) == "s.csv:4: 10 fields, the header has 11"
    lines = good_lines(5)
    lines[6] += ",7"
    assert str(refused(write_csv(lines))) == "s.csv:8: 12 fields, the header has 11"


def test_unknown_sensor_is_refused_listing_known_names(write_csv: WriteCsv) -> None:
    lines = good_lines(3)
    lines[1] = row(0.003, "elbow")
    err = refused(write_csv(lines))
    assert err.line == 3 and "unknown sensor 'elbow'" in str(err)
    assert "upper, lower" in str(err) and "trunk" in str(err)


def test_extension_sensor_is_read_with_a_warning_and_strict_refuses(write_csv: WriteCsv) -> None:
    lines = [*good_lines(10), *(row(i * 0.02 + 0.001, "trunk") for i in range(10))]
    path = write_csv(lines)
    s = read_session(path)
    assert len(s.stream("trunk")) == 10 and len(s.stream("upper")) == 10
    assert any("extension sensor 'trunk'" in w for w in s.warnings)
    assert "strict" in str(refused(path, strict=True))


def test_registered_and_declared_sensor_names(write_csv: WriteCsv, tmp_path: Path) -> None:
    register_extension_sensor("pelvis_2")
    path = write_csv([row(0.0, "pelvis_2"), row(0.0, "upper")])
    assert len(read_session(path, unit_checks=False).stream("pelvis_2")) == 1
    with pytest.raises(ValueError, match="lowercase"):
        register_extension_sensor("Bad Name")
    # A name the sidecar declares needs no registration and gives no warning.
    path = write_csv([row(0.0, "hand"), row(0.0, "upper")], name="d.csv")
    (tmp_path / "d.json").write_text(json.dumps({"sensors": ["upper", "hand"]}))
    s = read_session(path, unit_checks=False)
    assert len(s.stream("hand")) == 1 and s.warnings == []


def test_nan_inf_and_empty_samples_are_skipped_and_counted(write_csv: WriteCsv) -> None:
    lines = good_lines(10)
    lines[4] = lines[4].replace("9.8", "nan", 1)
    lines[7] = lines[7].replace("21,", "inf,", 1)
    lines[9] = lines[9].replace(",-4,", ",,", 1)
    lines[11] = lines[11].replace("0.1,", "-Infinity,", 1)
    path = write_csv(lines)
    s = read_session(path)
    assert s.skipped.nonfinite == 4
    assert len(s.stream("upper")) + len(s.stream("lower")) == 16
    assert all(np.isfinite(st.acc).all() and np.isfinite(st.mag).all() for st in s.streams.values())
    assert any("s.csv:6: skipped 4 rows with NaN" in w for w in s.warnings)
    assert refused(path, strict=True).line == 6


def test_truncated_last_line_is_dropped_with_a_warning(write_csv: WriteCsv) -> None:
    lines = good_lines(10)
    for cut in (5, 14, len(lines[-1]) - 6):  # inside t, after the name, inside a value list
        partial = [*lines[:-1], lines[-1][:cut]]
        path = write_csv(partial, end="")
        s = read_session(path)
        assert s.skipped.truncated == 1, cut
        assert len(s.stream("upper")) == 10 and len(s.stream("lower")) == 9
        assert any("truncated last line dropped" in w for w in s.warnings)
        assert "truncated" in str(refused(path, strict=True))


def test_complete_unterminated_last_line_is_kept(write_csv: WriteCsv) -> None:
    s = read_session(write_csv(good_lines(10), end=""))
    assert len(s.stream("lower")) == 10 and s.warnings == []


def test_bad_line_in_the_middle_is_not_taken_for_truncation(write_csv: WriteCsv) -> None:
    lines = good_lines(10)
    lines[5] = lines[5][:20]
    assert refused(write_csv(lines)).line == 7


def test_t_going_back_is_refused_naming_both_lines(write_csv: WriteCsv) -> None:
    lines = [row(0.0), row(0.02), row(0.01), row(0.04)]
    err = refused(write_csv(lines))
    assert err.line == 4 and "t goes back from 0.020000 to 0.010000" in str(err)
    assert "after line 3" in str(err)


def test_two_sensors_may_interleave_out_of_global_order(write_csv: WriteCsv) -> None:
    lines = [row(0.0), row(0.05, "lower"), row(0.02), row(0.07, "lower"), row(0.04)]
    s = read_session(write_csv(lines), unit_checks=False)
    assert len(s.stream("upper")) == 3 and len(s.stream("lower")) == 2


def test_duplicate_t_is_skipped_and_counted(write_csv: WriteCsv) -> None:
    lines = [row(0.0), row(0.02), row(0.02, acc=(0.2, 0.0, 9.7)), row(0.02), row(0.04)]
    path = write_csv(lines)
    s = read_session(path, unit_checks=False)
    np.testing.assert_array_equal(s.stream("upper").t, [0.0, 0.02, 0.04])
    np.testing.assert_array_equal(s.stream("upper").acc[1], [0.1, -0.2, 9.8])  # the first kept
    assert s.skipped.duplicate_t == 2
    assert any("s.csv:4: sensor 'upper': skipped 2 rows repeating" in w for w in s.warnings)
    assert refused(path, strict=True).line == 4


def test_time_checks_find_repeats_and_steps_back_across_row_blocks(
    write_csv: WriteCsv, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Blocks of 2 steps: repeats in several blocks and at a block boundary, the step back
    # in a later block than the first repeat.
    from threedarm_gui.core import row_blocks

    monkeypatch.setattr(row_blocks, "BLOCK_ROWS", 2)
    times = [0.0, 0.02, 0.02, 0.04, 0.06, 0.06, 0.06, 0.08, 0.1, 0.12, 0.12]
    s = read_session(write_csv([row(t) for t in times]), unit_checks=False)
    np.testing.assert_array_equal(s.stream("upper").t, [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12])
    assert s.skipped.duplicate_t == 4
    assert any("s.csv:4: sensor 'upper': skipped 4 rows repeating" in w for w in s.warnings)
    err = refused(write_csv([row(t) for t in [*times[:8], 0.07, 0.1]]))
    assert err.line == 10 and "t goes back from 0.080000 to 0.070000" in str(err)
    assert "after line 9" in str(err)


def test_sensor_declared_but_without_rows(write_csv: WriteCsv, tmp_path: Path) -> None:
    path = write_csv(good_lines(5, sensors=("upper",)))
    (tmp_path / "s.json").write_text(json.dumps({"sensors": ["upper", "lower"]}))
    s = read_session(path)
    assert any("'lower' is declared in the sidecar but has no rows" in w for w in s.warnings)
    with pytest.raises(SessionFormatError, match=r"no rows for sensor 'lower' \(sensors present"):
        s.stream("lower")


def test_extra_columns_are_kept_and_text_is_tolerated(write_csv: WriteCsv) -> None:
    header = HEADER + ",seq,rssi,note"
    lines = [row(i * 0.02, extra=(i, -60 - i, "ok")) for i in range(5)]
    s = read_session(write_csv(lines, header=header))
    up = s.stream("upper")
    assert s.extra_columns == ("seq", "rssi", "note")
    np.testing.assert_array_equal(up.extra["seq"], np.arange(5.0))
    np.testing.assert_array_equal(up.extra["rssi"], -60.0 - np.arange(5))
    assert "note" not in up.extra  # no number at all: left out
    assert any("not numbers" in w for w in s.warnings)
    lines = [row(i * 0.02, extra=("" if i == 2 else i,)) for i in range(5)]
    up = read_session(write_csv(lines, header=HEADER + ",seq", name="e.csv")).stream("upper")
    assert np.isnan(up.extra["seq"][2]) and up.extra["seq"][3] == 3.0


def test_crlf_bom_blank_lines_and_spaces(write_csv: WriteCsv, tmp_path: Path) -> None:
    text = "\ufeff" + HEADER + "\r\n" + "\r\n".join(good_lines(5)) + "\r\n\r\n"
    text = text.replace(",9.8,", ", 9.8 ,")
    path = tmp_path / "w.csv"
    path.write_bytes(text.encode("utf-8"))
    s = read_session(path)
    assert len(s.stream("upper")) == 5 and s.skipped.blank == 1
    assert s.stream("upper").acc[0, 2] == 9.8


def test_numbers_parse_exactly_like_python_float(write_csv: WriteCsv) -> None:
    rng = np.random.default_rng(3)
    values = rng.normal(size=(400, 9)) * 10.0 ** rng.integers(-12, 12, (400, 9))
    reprs = [[repr(float(v)) for v in r] for r in values]  # 17 digits: the exact re-parse path
    g7 = [[f"{v:.7g}" for v in r] for r in values]  # the fast path
    odd = ["1e5", "-0", "+3.5", "1.5E-3", ".5", "5.", "0.000000000000000000001234", "1e-320"]
    for k, table in enumerate((reprs, g7)):
        lines = [f"{i * 0.01:.6f},upper," + ",".join(r) for i, r in enumerate(table)]
        lines.append(f"{4.01:.6f},upper," + ",".join([*odd, "7"]))
        st = read_session(write_csv(lines, name=f"n{k}.csv"), unit_checks=False).stream("upper")
        got = np.hstack([st.acc, st.gyr, st.mag])
        want = np.array([[float(x) for x in r] for r in table] + [[float(x) for x in odd] + [7.0]])
        np.testing.assert_array_equal(got, want)


def test_gaps_in_line_numbers_count_blank_lines(write_csv: WriteCsv) -> None:
    lines = [*good_lines(2), "", "", row(1.0, "elbow")]
    assert refused(write_csv(lines)).line == 8


def test_invalid_sidecar_refuses_the_session(write_csv: WriteCsv, tmp_path: Path) -> None:
    path = write_csv(good_lines(2))
    (tmp_path / "s.json").write_text("{not json")
    assert str(refused(path)).startswith("s.json:1: invalid JSON")
    (tmp_path / "s.json").write_text(json.dumps({"upper_length_m": 30}))
    assert "centimetres" in str(refused(path))
