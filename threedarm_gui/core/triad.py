"""TRIAD: orientation from one accelerometer and one magnetometer reading (thesis 3.5.1).

Corrected against the thesis (eq. 3.9–3.11 build ``R = [g×m, m×g, g]``, whose first two
columns are anti-parallel, so R is singular, and the cross products are not normalised).
The proper TRIAD builds an orthonormal triad from each pair of vectors:

    sensor:  t1 = f/|f|,   t2 = (f×m)/|f×m|,   t3 = t1×t2
    earth:   r1 = up,      r2 = (up×north)/|…|, r3 = r1×r2

with ``f`` the specific force (points up at rest) and ``m`` the magnetic field, and returns
``R_ENU_sensor = [r1 r2 r3] · [t1 t2 t3]ᵀ``: it takes sensor-frame vectors to ENU (x east,
y magnetic north, z up). Gravity is the primary vector, so a disturbed magnetometer moves
only the heading, never the inclination.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core import quaternion as qt

Array = NDArray[np.float64]

# Earth triad for up = (0,0,1), north = (0,1,0): r2 = up × north = west, r3 = r1 × r2 = south.
_EARTH_TRIAD: Array = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def triad_matrix(acc: ArrayLike, mag: ArrayLike) -> Array:
    """Rotation matrices ``R_ENU_sensor`` (..., 3, 3) from ``acc`` m/s² and ``mag`` µT (..., 3).

    Raises ``ValueError`` where the accelerometer is zero or the two vectors are parallel
    (no heading can be defined) or a value is not finite.
    """
    f = np.asarray(acc, dtype=np.float64)
    m = np.asarray(mag, dtype=np.float64)
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(m))):
        raise ValueError("TRIAD needs finite accelerometer and magnetometer readings")
    nf = np.linalg.norm(f, axis=-1, keepdims=True)
    c = np.cross(f, m)
    nc = np.linalg.norm(c, axis=-1, keepdims=True)
    if np.any(nf == 0.0) or np.any(nc <= 1e-9 * nf * np.linalg.norm(m, axis=-1, keepdims=True)):
        raise ValueError("TRIAD needs a non-zero accelerometer reading not parallel to the field")
    t1 = f / nf
    t2 = c / nc
    t3 = np.cross(t1, t2)
    sensor_triad = np.stack([t1, t2, t3], axis=-1)  # columns t1 t2 t3
    out: Array = _EARTH_TRIAD @ np.swapaxes(sensor_triad, -1, -2)
    return out


def triad_quaternion(acc: ArrayLike, mag: ArrayLike) -> Array:
    """Quaternion(s) ``q_ENU_sensor`` (..., 4) of :func:`triad_matrix`."""
    return qt.from_matrix(triad_matrix(acc, mag))
