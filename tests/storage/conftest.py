"""Small session fixtures written by hand into tmp_path."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

HEADER = "t,sensor,ax,ay,az,gx,gy,gz,mx,my,mz"


def row(
    t: float,
    sensor: str = "upper",
    acc: Sequence[float] = (0.1, -0.2, 9.8),
    gyr: Sequence[float] = (0.01, 0.02, -0.01),
    mag: Sequence[float] = (21.0, -4.0, -40.0),
    extra: Sequence[object] = (),
) -> str:
    """One data line (without newline) of a plausible resting sensor."""
    vals = [f"{t:.6f}", sensor, *(f"{v:.7g}" for v in (*acc, *gyr, *mag)), *map(str, extra)]
    return ",".join(vals)


def good_lines(n: int = 20, sensors: Sequence[str] = ("upper", "lower")) -> list[str]:
    """``n`` rows per sensor at 50 Hz, interleaved."""
    return [row(i * 0.02 + k * 0.003, s) for i in range(n) for k, s in enumerate(sensors)]


WriteCsv = Callable[..., Path]


@pytest.fixture
def write_csv(tmp_path: Path) -> WriteCsv:
    """``write_csv(lines, header=HEADER, name="s.csv", end="\\n")`` → path."""

    def _write(
        lines: Sequence[str],
        header: str | None = HEADER,
        name: str = "s.csv",
        end: str = "\n",
    ) -> Path:
        path = tmp_path / name
        body = ([header] if header is not None else []) + list(lines)
        path.write_text("\n".join(body) + (end if body else ""), encoding="utf-8")
        return path

    return _write
