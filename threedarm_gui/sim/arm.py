"""Rigid two-segment arm kinematics with exact rates and accelerations.

A segment's orientation is a chain of elementary rotations about fixed unit axes,
``q = Q₁ ⊗ Q₂ ⊗ … ⊗ Qₙ`` with ``Qₖ = rot(aₖ, θₖ(t))``. Appending a factor to a frame F
with body rate ω and body angular acceleration α (both in F's axes) gives, in the new
frame F' = F ⊗ Q:

    ω' = Qᵀω + a θ'
    α' = Qᵀα + a θ'' − θ' a × (Qᵀω)

(``a`` is the same in F and F' because Q turns about it). The body-frame derivative of
ω is the world-frame angular acceleration expressed in body axes, so the acceleration of
a body-fixed point ``p = R r`` is ``R (α × r + ω × (ω × r))``: everything is analytic.

Upper arm: the shoulder chain (see ``movements``). Forearm: the upper arm's chain then
``Ry(elbow flexion) ⊗ Rz(pronation)``, so q_lower_GB = q_upper_GB ⊗ Ry(flex) ⊗ Rz(pron).
A left arm is the mirror image of a right arm in the sagittal plane (y → −y): every
chain axis ``a`` becomes ``(−a_x, a_y, −a_z)``, so abduction, shoulder rotation and
pronation turn the other way while flexions do not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.sim.angles import AngleFn

Array = NDArray[np.float64]

X_AXIS = (1.0, 0.0, 0.0)
Y_AXIS = (0.0, 1.0, 0.0)
Z_AXIS = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Factor:
    """One elementary rotation of a chain: unit ``axis`` (3,) and its angle trajectory."""

    axis: tuple[float, float, float]
    angle: AngleFn


def mirror_axis(axis: tuple[float, float, float]) -> tuple[float, float, float]:
    """The axis that turns the mirrored (left) arm: reflection y → −y of a rotation."""
    return (-axis[0], axis[1], -axis[2])


def mirror_quat(q: Array) -> Array:
    """Quaternion(s) (..., 4) of the reflected rotation M R M with M = diag(1, −1, 1)."""
    out: Array = q * np.array([1.0, -1.0, 1.0, -1.0])
    return out


@dataclass
class SegmentMotion:
    """Orientation and rates of one frame along a chain, at N times.

    ``q`` (N, 4) orientation in GB; ``omega`` (N, 3) body rate in rad/s in the frame's own
    axes; ``alpha`` (N, 3) its time derivative, rad/s², in the frame's own axes.
    """

    q: Array
    omega: Array
    alpha: Array


def cross(a: Array, b: Array) -> Array:
    """Cross product of (..., 3) arrays (broadcast); faster than ``np.cross`` here."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(q: Array, v: Array) -> Array:
    """``qt.rotate`` (v_A = q_AB ⊗ v_B ⊗ q_AB*) with the fast cross product."""
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    out: Array = v + q[..., :1] * t + cross(u, t)
    return out


def _rotate_inv(q: Array, v: Array) -> Array:
    return rotate(q * np.array([1.0, -1.0, -1.0, -1.0]), v)


def append_factors(start: SegmentMotion, factors: Sequence[Factor], t: Array) -> SegmentMotion:
    """Extend a chain by ``factors`` evaluated at times ``t`` (N,) s (see module doc)."""
    q, w, al = start.q, start.omega, start.alpha
    for f in factors:
        theta, rate, acc = f.angle(t)
        if not (np.any(theta) or np.any(rate) or np.any(acc)):
            continue  # identity over this whole chunk (e.g. faded-out sway)
        a = np.asarray(f.axis, dtype=np.float64)
        qf = qt.from_axis_angle(a, theta)
        w_in = _rotate_inv(qf, w)
        al = _rotate_inv(qf, al) + acc[:, None] * a - rate[:, None] * cross(a, w_in)
        w = w_in + rate[:, None] * a
        q = qt.multiply(q, qf)
    return SegmentMotion(q, w, al)


def rest(n: int) -> SegmentMotion:
    """The fixed GB frame at ``n`` times (identity, no motion)."""
    return SegmentMotion(np.tile(qt.IDENTITY, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)))


def point_acceleration(m: SegmentMotion, r_body: Array) -> Array:
    """Acceleration (N, 3) m/s² in GB of a point fixed at ``r_body`` (3,) m in the frame."""
    w, al = m.omega, m.alpha
    local = cross(al, r_body) + cross(w, cross(w, r_body))
    return rotate(m.q, local)


@dataclass
class ArmMotion:
    """Exact kinematics of the arm at N times (all in GB, SI units).

    ``upper``/``lower``: segment frames; ``elbow``/``wrist`` (N, 3) m positions and
    ``elbow_acc``/``wrist_acc`` (N, 3) m/s² their second derivatives.
    """

    upper: SegmentMotion
    lower: SegmentMotion
    elbow: Array
    wrist: Array
    elbow_acc: Array
    wrist_acc: Array


def arm_motion(
    shoulder: Sequence[Factor],
    elbow: Sequence[Factor],
    t: Array,
    upper_length_m: float,
    lower_length_m: float,
    with_lower: bool = True,
) -> ArmMotion:
    """Evaluate the arm chains at times ``t`` (N,) s.

    ``shoulder``: factors from GB to the upper-arm frame; ``elbow``: factors from the upper
    arm to the forearm frame (flexion about y, then pronation about z). Axes must already
    be mirrored for a left arm. ``with_lower=False`` skips the forearm (its fields are
    then NaN), for the upper sensor alone.
    """
    upper = append_factors(rest(len(t)), shoulder, t)
    r_u = np.array([0.0, 0.0, -upper_length_m])
    r_l = np.array([0.0, 0.0, -lower_length_m])
    elbow_pos = rotate(upper.q, r_u)
    elbow_acc = point_acceleration(upper, r_u)
    if not with_lower:
        nan3 = np.full_like(elbow_pos, np.nan)
        nan_seg = SegmentMotion(np.full_like(upper.q, np.nan), nan3, nan3.copy())
        return ArmMotion(upper, nan_seg, elbow_pos, nan3.copy(), elbow_acc, nan3.copy())
    lower = append_factors(upper, elbow, t)
    wrist_pos = elbow_pos + rotate(lower.q, r_l)
    wrist_acc = elbow_acc + point_acceleration(lower, r_l)
    return ArmMotion(upper, lower, elbow_pos, wrist_pos, elbow_acc, wrist_acc)
