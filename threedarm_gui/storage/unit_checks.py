"""Plausibility checks of a sensor's units and range (cheap, vectorised).

Each check returns warnings (strings naming the sensor); the reader turns them into
errors in strict mode. Thresholds and why:

* accelerometer: the median norm is ~9.81 m/s² for a body segment (mostly near rest);
  a median in 0.5–2 means the file is in g; outside 5–15 m/s² is suspicious anyhow.
* gyroscope: arm motion rarely exceeds 15 rad/s (≈ 860 °/s); a 99th percentile norm
  above 25 rad/s (≈ 1430 °/s) means the file is almost surely in °/s.
* magnetometer: the earth's field is 25–65 µT; a median norm in 0.15–0.8 looks like gauss
  (or 0.015–0.08 like mT), in 10 000–100 000 like nT, in 200–800 like mG; otherwise
  outside 10–150 µT is reported as disturbed or mis-scaled. An all-zero magnetometer
  (a 6-axis device) is reported too.
* saturation: a run of at least ``SATURATION_RUN`` consecutive samples equal to a
  channel's extreme value, where that extreme is beyond what the quantity reaches
  unsaturated in normal use (|a| ≥ 19 m/s² ≈ a ±2 g range; |ω| ≥ 4 rad/s ≈ ±250 °/s;
  |B| ≥ 200 µT).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.samples import SensorStream

SATURATION_RUN = 3
_SATURATION_MIN = {"acc": 19.0, "gyr": 4.0, "mag": 200.0}
_AXES = ("x", "y", "z")
_PREFIX = {"acc": "a", "gyr": "g", "mag": "m"}


def _norm(v: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = np.sqrt(np.einsum("ij,ij->i", v, v))
    return out


def check_accelerometer(sensor: str, acc: NDArray[np.float64]) -> list[str]:
    """Warn when ``acc`` (N, 3) does not look like m/s²."""
    med = float(np.median(_norm(acc)))
    if 0.5 <= med <= 2.0:
        return [
            f"sensor {sensor}: accelerometer median norm {med:.3g} looks like g, "
            "the format needs m/s² (multiply by 9.81)"
        ]
    if not 5.0 <= med <= 15.0:
        return [f"sensor {sensor}: accelerometer median norm {med:.3g} m/s² is far from 9.81"]
    return []


def check_gyroscope(sensor: str, gyr: NDArray[np.float64]) -> list[str]:
    """Warn when ``gyr`` (N, 3) looks like °/s rather than rad/s."""
    p99 = float(np.percentile(_norm(gyr), 99))
    if p99 > 25.0:
        return [
            f"sensor {sensor}: gyroscope 99th percentile norm {p99:.3g} rad/s is far above "
            "arm motion: looks like °/s, the format needs rad/s"
        ]
    return []


def check_magnetometer(sensor: str, mag: NDArray[np.float64]) -> list[str]:
    """Warn when ``mag`` (N, 3) does not look like the earth's field in µT."""
    norm = _norm(mag)
    if not np.any(norm > 0.0):
        return [f"sensor {sensor}: magnetometer reads zero throughout (no magnetometer?)"]
    med = float(np.median(norm))
    if 10.0 <= med <= 150.0:
        return []
    units = (
        (0.015, 0.08, "mT"),
        (0.15, 0.8, "gauss"),
        (200.0, 800.0, "mG"),
        (1.0e4, 1.0e5, "nT"),
    )
    for lo, hi, unit in units:
        if lo <= med <= hi:
            return [
                f"sensor {sensor}: magnetometer median norm {med:.3g} looks like {unit}, "
                "the format needs µT"
            ]
    return [f"sensor {sensor}: magnetometer median norm {med:.3g} µT is far from 20–70 µT"]


def _flat_run_samples(x: NDArray[np.float64], value: float, run: int) -> int:
    """Samples of ``x`` in runs of ≥ ``run`` consecutive values equal to ``value``."""
    eq = np.concatenate(([False], x == value, [False]))
    edges = np.flatnonzero(eq[1:] != eq[:-1])
    lengths = edges[1::2] - edges[::2]
    return int(lengths[lengths >= run].sum())


def check_saturation(sensor: str, stream: SensorStream) -> list[str]:
    """Warn, with counts, about flat runs at a channel's extreme value."""
    found: list[str] = []
    for quantity in ("acc", "gyr", "mag"):
        v: NDArray[np.float64] = getattr(stream, quantity)
        if v.shape[0] < SATURATION_RUN:
            continue
        for axis in range(3):
            col = v[:, axis]
            for extreme in (float(col.max()), float(col.min())):
                if abs(extreme) < _SATURATION_MIN[quantity]:
                    continue
                count = _flat_run_samples(col, extreme, SATURATION_RUN)
                if count:
                    found.append(
                        f"sensor {sensor}: {_PREFIX[quantity]}{_AXES[axis]} looks saturated: "
                        f"{count} samples in flat runs at {extreme:.7g}"
                    )
    return found


def check_units(sensor: str, stream: SensorStream) -> list[str]:
    """All unit and range checks of one sensor's stream (empty list when plausible)."""
    if len(stream) == 0:
        return []
    return [
        *check_accelerometer(sensor, stream.acc),
        *check_gyroscope(sensor, stream.gyr),
        *check_magnetometer(sensor, stream.mag),
        *check_saturation(sensor, stream),
    ]
