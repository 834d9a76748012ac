"""Orientation error metrics of BROAD (Laidig, Caruso, Cereatti, Seel 2021).

The error quaternion is taken in the earth frame, ``q_err = q_est ⊗ q_ref⁻¹``, with both
quaternions the orientation of the sensor frame relative to the earth frame (scalar
first, shape ``(N, 4)``). From it, in radians:

* total error       ``2·acos|w|``
* heading error     ``2·atan(|z| / |w|)``  (rotation about the earth's vertical)
* inclination error ``2·acos(√(w² + z²))`` (what is left after removing the heading part)

Each is summarised as the RMS over the movement samples, NaN samples ignored. For a 6D
estimate (no magnetometer) the earth frame's heading is arbitrary: remove one constant
heading offset (the one that minimises the RMS total error) before computing the total.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from threedarm_gui.core import quaternion as qm

Array = NDArray[np.float64]


def error_quaternion(q_est: ArrayLike, q_ref: ArrayLike) -> Array:
    """``q_err = q_est ⊗ q_ref⁻¹`` (earth-frame error), shape (N, 4); NaN rows stay NaN."""
    est = qm.as_quat(q_est)
    ref = qm.as_quat(q_ref)
    ref_inv = qm.conjugate(ref) / np.sum(ref * ref, axis=-1, keepdims=True)
    return qm.multiply(est, ref_inv)


def total_error_rad(q_err: ArrayLike) -> Array:
    """Total rotation angle of ``q_err`` (rad), ``2·acos|w|`` of the normalised quaternion."""
    e = _unit(q_err)
    out: Array = 2.0 * np.arccos(np.clip(np.abs(e[..., 0]), 0.0, 1.0))
    return out


def heading_error_rad(q_err: ArrayLike) -> Array:
    """Heading part of ``q_err`` (rad), ``2·atan(|z| / |w|)``."""
    e = _unit(q_err)
    out: Array = 2.0 * np.arctan2(np.abs(e[..., 3]), np.abs(e[..., 0]))
    return out


def inclination_error_rad(q_err: ArrayLike) -> Array:
    """Inclination part of ``q_err`` (rad), ``2·acos(√(w² + z²))``."""
    e = _unit(q_err)
    c = np.sqrt(e[..., 0] ** 2 + e[..., 3] ** 2)
    out: Array = 2.0 * np.arccos(np.clip(c, 0.0, 1.0))
    return out


def rms(x: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Root mean square of ``x`` over ``mask`` (bool, same shape), NaN values ignored."""
    a = np.asarray(x, dtype=np.float64)
    keep = np.isfinite(a)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)
    if not np.any(keep):
        return float("nan")
    return float(np.sqrt(np.mean(a[keep] ** 2)))


def remove_heading_offset(
    q_est: ArrayLike, q_ref: ArrayLike, mask: ArrayLike | None = None
) -> Array:
    """``q_est`` rotated about the earth's z axis by the constant angle that best matches ``q_ref``.

    The angle minimises the RMS total error over ``mask`` (NaN rows ignored); it is found
    by a coarse grid over ±180° refined with a bounded scalar search. Shape (N, 4).
    """
    est = qm.as_quat(q_est)
    ref = qm.as_quat(q_ref)
    keep = np.all(np.isfinite(est), axis=-1) & np.all(np.isfinite(ref), axis=-1)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)
    if not np.any(keep):
        return est.copy()
    e = error_quaternion(est[keep], ref[keep])

    def cost(angle: float) -> float:
        rz = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
        return float(np.mean(total_error_rad(qm.multiply(rz, e)) ** 2))

    grid = np.linspace(-np.pi, np.pi, 73)
    best = float(grid[int(np.argmin([cost(a) for a in grid]))])
    step = grid[1] - grid[0]
    res = minimize_scalar(
        cost, bounds=(best - step, best + step), method="bounded", options={"xatol": 1e-7}
    )
    angle = float(res.x)
    rz = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    return qm.multiply(rz, est)


@dataclass(frozen=True, slots=True)
class OrientationErrors:
    """RMS errors of one trial in degrees (movement samples, NaN ignored)."""

    total_deg: float
    heading_deg: float
    inclination_deg: float


def broad_errors(
    q_est: ArrayLike, q_ref: ArrayLike, movement: ArrayLike | None = None, *, six_d: bool = False
) -> OrientationErrors:
    """BROAD's RMS errors (deg) of ``q_est`` against ``q_ref`` (both (N, 4), sensor→earth).

    ``movement`` (N,) bool selects the evaluated samples (all when ``None``). With
    ``six_d`` one constant heading offset is removed first (for estimates without
    magnetometer, whose heading is arbitrary).
    """
    est = qm.as_quat(q_est)
    ref = qm.as_quat(q_ref)
    if est.shape != ref.shape:
        raise ValueError(f"estimate {est.shape} and reference {ref.shape} differ in shape")
    mask = np.ones(len(est), dtype=bool) if movement is None else np.asarray(movement, bool)
    if six_d:
        est = remove_heading_offset(est, ref, mask)
    e = error_quaternion(est, ref)
    return OrientationErrors(
        total_deg=float(np.degrees(rms(total_error_rad(e), mask))),
        heading_deg=float(np.degrees(rms(heading_error_rad(e), mask))),
        inclination_deg=float(np.degrees(rms(inclination_error_rad(e), mask))),
    )


def _unit(q: ArrayLike) -> Array:
    a = qm.as_quat(q)
    out: Array = a / np.linalg.norm(a, axis=-1, keepdims=True)
    return out
