"""Outages cut into simulated streams, and orientation errors, for the tests of coasting,
re-acquisition and outage smoothing."""

from __future__ import annotations

import numpy as np

from threedarm_gui.core.samples import SensorStream


def cut(s: SensorStream, t0: float, t1: float) -> SensorStream:
    """``s`` without its samples in ``[t0, t1)`` (s): an outage of that sensor."""
    k = (s.t < t0) | (s.t >= t1)
    return SensorStream(s.t[k], s.acc[k], s.gyr[k], s.mag[k], {n: v[k] for n, v in s.extra.items()})


def angle_deg(q: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Rotation angle (deg) between orientations ``q`` and ``q_true`` (N, 4), [w, x, y, z]."""
    dot = np.abs(np.sum(q * q_true, axis=1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))
