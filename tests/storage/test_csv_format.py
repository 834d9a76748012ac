"""The compiled formatter prints exactly what %-formatting prints; write_table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from threedarm_gui.storage import write_table
from threedarm_gui.storage.csv_format import ColumnFormat, RowFormatter

SPECIAL = [
    0.0,
    -0.0,
    0.5,
    1.5,
    2.5,
    -2.5,
    1e-5,
    1e-4,
    9.9999999,
    99999995.0,
    0.00001234,
    1e22,
    1e-30,
    5e-324,
    1.7976931348623157e308,
    123456.5,
    0.125,
    1e15,
    2**53,
]


def python_format(v: float, fmt: str) -> str:
    if np.isnan(v):
        return "nan"
    if np.isinf(v):
        return "inf" if v > 0 else "-inf"
    return fmt % v


@pytest.mark.parametrize("fmt", ["%.7g", "%.6f", "%.1g", "%.3g", "%.10g", "%.15g", "%.0f"])
def test_matches_percent_formatting(fmt: str) -> None:
    rng = np.random.default_rng(11)
    x = rng.normal(size=20_000) * 10.0 ** rng.integers(-9, 10, 20_000)
    x = np.concatenate([x, SPECIAL, [-v for v in SPECIAL], [np.nan, np.inf, -np.inf]])
    # Ties of decimal rounding (x.5 at the last digit) exercise the exact fallback.
    x = np.concatenate([x, np.arange(-50, 50) / 8.0, np.arange(1000) * 1e-6 + 0.0000005])
    cf = ColumnFormat.parse(fmt)
    if cf.kind == 1:  # %f: only values that fit 19 digits
        x = x[~(np.abs(x) >= 1e12)]
    out = RowFormatter([cf]).format_block(x[:, None]).decode().split("\n")[:-1]
    want = [python_format(float(v), fmt) for v in x]
    bad = [(float(v), a, b) for v, a, b in zip(x, out, want, strict=True) if a != b]
    assert bad == []


def test_unsupported_formats() -> None:
    for fmt in ("%s", "%.16g", "%e", "%.7f%"):
        with pytest.raises(ValueError, match="format"):
            ColumnFormat.parse(fmt)
    with pytest.raises(ValueError, match="too large"):
        RowFormatter([ColumnFormat.parse("%.6f")]).format_block(np.array([[1e300]]))


def test_write_table_numbers_and_text(tmp_path: Path) -> None:
    path = tmp_path / "out.csv"
    t = np.array([0.0, 0.02, 0.04])
    write_table(
        path,
        ["t", "flag", "x", "label"],
        [t, np.array([0, 1, 1]), np.array([1 / 3, -2.5e-7, np.nan]), np.array(["a", "b", "a"])],
        ["%.6f", "%d", "%.7g", "%.7g"],
    )
    assert path.read_text() == (
        "t,flag,x,label\n0.000000,0,0.3333333,a\n0.020000,1,-2.5e-07,b\n0.040000,1,nan,a\n"
    )
    assert not (tmp_path / "out.csv.tmp").exists()


def test_write_table_matches_savetxt_on_many_rows(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    cols = [np.arange(70_000) / 50.0] + [rng.normal(0, 0.4, 70_000) for _ in range(6)]
    fmts = ["%.6f"] + ["%.7g"] * 6
    write_table(tmp_path / "a.csv", [f"c{i}" for i in range(7)], cols, fmts)
    np.savetxt(
        tmp_path / "b.csv",
        np.column_stack(cols),
        fmt=fmts,
        delimiter=",",
        header=",".join(f"c{i}" for i in range(7)),
        comments="",
    )
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_write_table_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="header names"):
        write_table(tmp_path / "x.csv", ["a"], [np.zeros(2), np.zeros(2)])
    with pytest.raises(ValueError, match="one length"):
        write_table(tmp_path / "x.csv", ["a", "b"], [np.zeros(2), np.zeros(3)])
    with pytest.raises(ValueError, match="comma"):
        write_table(tmp_path / "x.csv", ["a,b"], [np.zeros(2)])
    with pytest.raises(ValueError, match="comma"):
        write_table(tmp_path / "x.csv", ["a"], [np.array(["x,y"])])
    assert not (tmp_path / "x.csv").exists()


def test_threaded_chunks_keep_their_order(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from threedarm_gui.storage import csv_format

    monkeypatch.setattr(csv_format, "CHUNK_ROWS", 700)
    rng = np.random.default_rng(9)
    block = np.column_stack([np.arange(10_000) / 50.0, rng.normal(size=10_000)])
    rf = RowFormatter([ColumnFormat.parse("%.6f"), ColumnFormat.parse("%.7g")])
    one, two = io.BytesIO(), io.BytesIO()
    rf.write(one, block, threads=1)
    rf.write(two, block, threads=2)
    assert one.getvalue() == two.getvalue()
    want = "".join(f"{a:.6f},{b:.7g}\n" for a, b in block)
    assert two.getvalue().decode() == want
