"""Unit and saturation checks, directly and through read_session."""

from __future__ import annotations

import numpy as np
import pytest

from tests.storage.conftest import WriteCsv, row
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.storage import SessionFormatError, read_session
from threedarm_gui.storage.unit_checks import check_units

rng = np.random.default_rng(4)
N = 2000


def stream(acc_scale: float = 1.0, gyr_scale: float = 1.0, mag_scale: float = 1.0) -> SensorStream:
    t = np.arange(N) * 0.02
    acc = (np.array([0.3, -0.2, 9.81]) + rng.normal(0, 0.3, (N, 3))) * acc_scale
    gyr = rng.normal(0, 2.0, (N, 3)) * gyr_scale
    mag = (np.array([21.0, -4.0, -40.0]) + rng.normal(0, 0.5, (N, 3))) * mag_scale
    return SensorStream(t, acc, gyr, mag)


def test_plausible_stream_has_no_warnings() -> None:
    assert check_units("upper", stream()) == []


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"acc_scale": 1 / 9.81}, "looks like g"),
        ({"acc_scale": 3.0}, "far from 9.81"),
        ({"gyr_scale": 180 / np.pi}, "looks like °/s"),
        ({"mag_scale": 0.01}, "looks like gauss"),
        ({"mag_scale": 0.001}, "looks like mT"),
        ({"mag_scale": 1000.0}, "looks like nT"),
        ({"mag_scale": 10.0}, "looks like mG"),
        ({"mag_scale": 0.2}, "far from 20–70"),
        ({"mag_scale": 4.0}, "far from 20–70"),
        ({"mag_scale": 0.0}, "reads zero"),
    ],
)
def test_unit_mistakes_are_named(kw: dict[str, float], needle: str) -> None:
    found = check_units("lower", stream(**kw))
    assert len(found) == 1 and needle in found[0] and found[0].startswith("sensor lower:")


def test_saturation_counts_flat_runs_at_the_extreme() -> None:
    s = stream()
    s.gyr[100:140, 1] = 34.906585  # ±2000 °/s range, pinned
    s.gyr[500:503, 1] = 34.906585
    s.gyr[900, 1] = 34.906585  # a single sample is no run
    s.acc[10:20, 0] = -39.2
    found = check_units("upper", s)
    assert any("gy looks saturated: 43 samples" in f for f in found), found
    assert any("ax looks saturated: 10 samples" in f for f in found), found


def test_quantised_repeats_of_ordinary_values_are_not_saturation() -> None:
    s = stream()
    s.mag[:] = np.repeat(s.mag[::4], 4, axis=0)  # a slower magnetometer, repeated
    assert check_units("upper", s) == []


def test_reader_warns_and_strict_refuses(write_csv: WriteCsv) -> None:
    lines = [row(i * 0.02, acc=(0.01, -0.02, 1.0)) for i in range(50)]
    path = write_csv(lines)
    s = read_session(path)
    assert any("looks like g" in w for w in s.warnings)
    assert read_session(path, unit_checks=False).warnings == []
    with pytest.raises(SessionFormatError, match="looks like g"):
        read_session(path, strict=True)
