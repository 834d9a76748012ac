"""The kinematic chain of thesis 3.6 and joint angles, in the GB frame.

Segment model (contract): at the calibration pose each segment frame is aligned with GB
and points along −z; ``elbow = R_U·(0,0,−l_U)``, ``wrist = elbow + R_L·(0,0,−l_L)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core import quaternion as qt

Array = NDArray[np.float64]

DOWN = np.array([0.0, 0.0, -1.0])


def joint_positions(
    q_upper: ArrayLike, q_lower: ArrayLike, upper_length_m: float, lower_length_m: float
) -> tuple[Array, Array]:
    """Elbow and wrist positions (..., 3) in m, GB frame, shoulder at the origin."""
    elbow = qt.rotate(q_upper, DOWN * upper_length_m)
    wrist = elbow + qt.rotate(q_lower, DOWN * lower_length_m)
    return elbow, wrist


def elbow_flexion_deg(q_upper: ArrayLike, q_lower: ArrayLike) -> Array:
    """Elbow flexion (deg): the forearm's long axis in the upper-arm frame, about its y axis.

    With ``q_L = q_U ⊗ Ry(φ) ⊗ Rz(ψ)`` the forearm z axis in the upper-arm frame is
    ``(sin φ, 0, cos φ)``, whatever the pronation ψ.
    """
    rel = qt.multiply(qt.conjugate(q_upper), q_lower)
    z = qt.rotate(rel, [0.0, 0.0, 1.0])
    out: Array = np.degrees(np.arctan2(z[..., 0], z[..., 2]))
    return out


def shoulder_elevation_deg(q_upper: ArrayLike) -> Array:
    """Angle (deg) between the upper arm and straight down (0 = hanging, 90 = horizontal)."""
    d = qt.rotate(q_upper, DOWN)
    out: Array = np.degrees(np.arccos(np.clip(-d[..., 2], -1.0, 1.0)))
    return out


def elbow_constraint(q_upper: ArrayLike, q_lower: ArrayLike) -> Array:
    """``Y_U · Z_L``: zero for any 2-DoF elbow (flexion about y_U, pronation about z_L)."""
    y_u = qt.rotate(q_upper, [0.0, 1.0, 0.0])
    z_l = qt.rotate(q_lower, [0.0, 0.0, 1.0])
    out: Array = np.sum(y_u * z_l, axis=-1)
    return out
