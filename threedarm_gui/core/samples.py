"""Sample records shared by every layer (pure data, no I/O).

Units are those of the session format: time in s on the session clock, accelerometer
specific force in m/s² (at rest the axis pointing up reads about +9.81), gyroscope in
rad/s (right-handed), magnetometer in µT, all in the sensor's own right-handed axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Sensor names of the session format (further names may be added later).
UPPER = "upper"
LOWER = "lower"
KNOWN_SENSORS: tuple[str, ...] = (UPPER, LOWER)


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One 9-axis sample of one sensor.

    ``acc`` m/s², ``gyr`` rad/s, ``mag`` µT: each a tuple of 3 floats in sensor axes.
    ``t`` s on the session clock. ``extra`` holds optional columns (e.g. ``seq``, ``rssi``).
    """

    t: float
    sensor: str
    acc: tuple[float, float, float]
    gyr: tuple[float, float, float]
    mag: tuple[float, float, float]
    extra: dict[str, float] = field(default_factory=dict)


@dataclass(slots=True)
class SensorStream:
    """All samples of one sensor as arrays.

    ``t`` (N,) s, strictly increasing; ``acc`` (N, 3) m/s²; ``gyr`` (N, 3) rad/s;
    ``mag`` (N, 3) µT; ``extra`` maps extra column names to (N,) arrays.
    """

    t: Array
    acc: Array
    gyr: Array
    mag: Array
    extra: dict[str, Array] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def until(self, t_end: float) -> SensorStream:
        """The samples stamped before ``t_end`` (s), as views (e.g. a session's start)."""
        n = int(np.searchsorted(self.t, t_end, side="left"))
        return SensorStream(
            self.t[:n], self.acc[:n], self.gyr[:n], self.mag[:n],
            {k: v[:n] for k, v in self.extra.items()},
        )  # fmt: skip

    def gyro_turned(self, matrix: Array) -> SensorStream:
        """The stream with each gyro reading ``g`` replaced by ``M g`` (``matrix`` (3, 3):
        a gyro correction, e.g. a self-calibration's scale and cross-axis matrix)."""
        gyr = np.asarray(self.gyr, dtype=np.float64) @ np.asarray(matrix, dtype=np.float64).T
        return SensorStream(self.t, self.acc, gyr, self.mag, self.extra)

    @staticmethod
    def from_samples(samples: list[ImuSample]) -> SensorStream:
        """Stack samples (of one sensor, in time order) into arrays."""
        n = len(samples)
        t = np.fromiter((s.t for s in samples), dtype=np.float64, count=n)
        acc = np.array([s.acc for s in samples], dtype=np.float64).reshape(n, 3)
        gyr = np.array([s.gyr for s in samples], dtype=np.float64).reshape(n, 3)
        mag = np.array([s.mag for s in samples], dtype=np.float64).reshape(n, 3)
        return SensorStream(t, acc, gyr, mag)

    def samples(self, sensor: str) -> list[ImuSample]:
        """The stream as a list of ``ImuSample`` (for feeding the streaming path)."""
        return [
            ImuSample(
                float(self.t[i]),
                sensor,
                (float(self.acc[i, 0]), float(self.acc[i, 1]), float(self.acc[i, 2])),
                (float(self.gyr[i, 0]), float(self.gyr[i, 1]), float(self.gyr[i, 2])),
                (float(self.mag[i, 0]), float(self.mag[i, 1]), float(self.mag[i, 2])),
            )
            for i in range(len(self))
        ]
