"""Ground truth of a simulated session on a time base, and its interpolation.

All positions are in metres in GB (shoulder at the origin), orientations are unit
quaternions [w, x, y, z] (``q_upper_gb`` = q_GB_upper-arm, i.e. segment → GB), angles in
degrees. Fields that a truth file does not carry are ``None`` after ``read_truth``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core import quaternion as qt

Array = NDArray[np.float64]


@dataclass
class TruthTrack:
    """Truth at N times.

    ``t`` (N,) s, increasing; ``elbow``/``wrist`` (N, 3) m in GB; ``q_upper_gb``,
    ``q_lower_gb`` (N, 4) segment orientations in GB; ``q_upper_sensor_gb``,
    ``q_lower_sensor_gb`` (N, 4) sensor orientations in GB; ``q_upper_sensor_enu``,
    ``q_lower_sensor_enu`` (N, 4) in ENU; ``shoulder_deg`` (N, 3) shoulder flexion,
    abduction, rotation; ``elbow_flexion_deg``, ``pronation_deg`` (N,); ``phase`` (N,)
    labels (``still``/``swing``/``moving``).
    """

    t: Array
    elbow: Array
    wrist: Array
    q_upper_gb: Array
    q_lower_gb: Array
    q_upper_sensor_gb: Array
    q_lower_sensor_gb: Array
    elbow_flexion_deg: Array
    pronation_deg: Array
    phase: NDArray[np.str_]
    q_upper_sensor_enu: Array | None = None
    q_lower_sensor_enu: Array | None = None
    shoulder_deg: Array | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def sensor_gb(self, sensor: str) -> Array:
        """Orientation (N, 4) of sensor ``upper``/``lower`` in GB."""
        return self.q_upper_sensor_gb if sensor == "upper" else self.q_lower_sensor_gb

    def at(self, t: ArrayLike) -> TruthTrack:
        """Truth at times ``t`` (M,) s: positions and angles linearly, orientations by
        slerp, phases from the preceding sample; clamped outside the time base."""
        tq = np.atleast_1d(np.asarray(t, dtype=np.float64))
        n = len(self.t)
        if n == 0:
            raise ValueError("cannot interpolate an empty truth track")
        if n == 1:
            i0 = np.zeros(len(tq), dtype=np.int64)
            i1 = i0
            f = np.zeros(len(tq))
        else:
            i1 = np.clip(np.searchsorted(self.t, tq, side="right"), 1, n - 1)
            i0 = i1 - 1
            dt = self.t[i1] - self.t[i0]
            f = np.clip((tq - self.t[i0]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)

        def lin(a: Array) -> Array:
            ff = f.reshape((-1,) + (1,) * (a.ndim - 1))
            out: Array = a[i0] + (a[i1] - a[i0]) * ff
            return out

        def sl(a: Array) -> Array:
            return qt.slerp(a[i0], a[i1], f)

        def opt_sl(a: Array | None) -> Array | None:
            return None if a is None else sl(a)

        ph_idx = np.where(f >= 1.0, i1, i0)
        return TruthTrack(
            t=tq,
            elbow=lin(self.elbow),
            wrist=lin(self.wrist),
            q_upper_gb=sl(self.q_upper_gb),
            q_lower_gb=sl(self.q_lower_gb),
            q_upper_sensor_gb=sl(self.q_upper_sensor_gb),
            q_lower_sensor_gb=sl(self.q_lower_sensor_gb),
            elbow_flexion_deg=lin(self.elbow_flexion_deg),
            pronation_deg=lin(self.pronation_deg),
            phase=self.phase[ph_idx],
            q_upper_sensor_enu=opt_sl(self.q_upper_sensor_enu),
            q_lower_sensor_enu=opt_sl(self.q_lower_sensor_enu),
            shoulder_deg=None if self.shoulder_deg is None else lin(self.shoulder_deg),
        )

    @staticmethod
    def concatenate(parts: list[TruthTrack]) -> TruthTrack:
        """Join tracks in time order (fields missing in any part are dropped)."""
        if not parts:
            raise ValueError("nothing to concatenate")

        def cat(name: str) -> Array:
            return np.concatenate([getattr(p, name) for p in parts])

        def opt(name: str) -> Array | None:
            if any(getattr(p, name) is None for p in parts):
                return None
            return cat(name)

        return TruthTrack(
            t=cat("t"),
            elbow=cat("elbow"),
            wrist=cat("wrist"),
            q_upper_gb=cat("q_upper_gb"),
            q_lower_gb=cat("q_lower_gb"),
            q_upper_sensor_gb=cat("q_upper_sensor_gb"),
            q_lower_sensor_gb=cat("q_lower_sensor_gb"),
            elbow_flexion_deg=cat("elbow_flexion_deg"),
            pronation_deg=cat("pronation_deg"),
            phase=np.concatenate([p.phase for p in parts]),
            q_upper_sensor_enu=opt("q_upper_sensor_enu"),
            q_lower_sensor_enu=opt("q_lower_sensor_enu"),
            shoulder_deg=opt("shoulder_deg"),
        )
