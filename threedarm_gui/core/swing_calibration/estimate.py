"""Estimation of the calibration from the detected phases (derivations in the docstrings).

Still pose, per sensor (arm hanging down, palm facing the thigh: segment frames = GB):

* up direction in the sensor frame ``z_s = f̄/|f̄|`` (the specific force points up at rest),
  local gravity ``g = |f̄|``, gyro bias ``b = ω̄``.

Swing, per sensor (straight arm rotating about the shoulder about a fixed axis ``a``):

* With ``R(t) = Rot(a, θ(t))·R₀`` the body rate is ``ω_s = Rᵀ a θ̇ = R₀ᵀ a θ̇``: the *same*
  direction in the sensor frame for the whole swing. Its principal axis (largest eigenvector
  of Σ ω ωᵀ) is ``a`` in sensor axes, up to sign. The sign is that of the outgoing half: the
  integrated angle ∫ω·a dt is positive at its extreme. Abduction of the right arm is a
  positive rotation about GB x, of the left arm a negative one, so x_GB = ±a.
* GB in sensor axes: z_s as above, x_s = ±a made orthogonal to z_s, y_s = z_s × x_s. The
  matrix with rows x_s, y_s, z_s takes sensor vectors to GB = segment frame at the still
  pose: it *is* the sensor-to-segment rotation.
* Shoulder-to-sensor vector ``r`` (sensor axes, constant on a rigid arm rotating about the
  shoulder): the sensor position is ``p = R r``, so ``p̈ = R(ω̇ × r + ω × (ω × r))`` and the
  accelerometer reads ``f = Rᵀ(p̈ − g_vec) = ω̇ × r + ω × (ω × r) + g·u`` with ``u`` the up
  direction in sensor axes. ``u(t)`` comes from integrating the bias-corrected gyroscope from
  the still pose (no integration of acceleration), so ``f − g·u = A(t)·r`` with
  ``A = [ω̇]× + [ω]×²`` is linear in r; it is solved by Huber-weighted least squares (IRLS)
  with ω̇ from a Savitzky–Golay differentiator. |r_upper| = l_U (sensor at the elbow),
  |r_lower| = l_U + l_L (sensor at the wrist, same rigid straight arm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.swing_calibration.phases import up_direction_track
from threedarm_gui.core.swing_calibration.signals import (
    CalibrationError,
    moving_average,
    smooth_and_derivative,
)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StillStats:
    """One sensor in the still pose (sensor axes).

    ``up`` (3,) unit; ``gravity_m_s2``; ``gyro_bias_rad_s`` (3,); ``mag_uT`` (3,) mean field;
    ``spread_deg``: largest angle of the (0.5 s smoothed) gravity direction from its mean;
    ``gyro_rms_rad_s``: RMS of the bias-corrected rate (noise plus any movement).
    """

    up: Array
    gravity_m_s2: float
    gyro_bias_rad_s: Array
    mag_uT: Array
    spread_deg: float
    gyro_rms_rad_s: float


def still_stats(acc: Array, gyr: Array, mag: Array, dt: float) -> StillStats:
    """Statistics of one sensor over the still-pose samples ``acc``/``gyr``/``mag`` (N, 3)."""
    if len(acc) < 5:
        raise CalibrationError("the still pose is too short to measure")
    f_mean = acc.mean(axis=0)
    g = float(np.linalg.norm(f_mean))
    up = f_mean / g
    bias = gyr.mean(axis=0)
    smooth = moving_average(acc, max(1, round(0.5 / dt)))
    smooth = smooth / np.linalg.norm(smooth, axis=1, keepdims=True)
    spread = float(np.degrees(np.max(np.arccos(np.clip(smooth @ up, -1.0, 1.0)))))
    rms = float(np.sqrt(np.mean(np.sum((gyr - bias) ** 2, axis=1))))
    return StillStats(up, g, bias, mag.mean(axis=0), spread, rms)


@dataclass(frozen=True)
class SwingAxis:
    """Principal rotation axis of a swing in sensor axes.

    ``axis`` (3,) unit, signed along the outgoing (first) half of the swing;
    ``wobble_deg`` = atan(√((λ₂+λ₃)/λ₁)) of the rate scatter (0 for a single-axis swing);
    ``peak_rate_rad_s`` the largest |ω|; ``amplitude_deg`` the largest integrated angle.
    """

    axis: Array
    wobble_deg: float
    peak_rate_rad_s: float
    amplitude_deg: float


def swing_axis(gyr_rad_s: Array, dt: float) -> SwingAxis:
    """Principal axis of bias-corrected body rates ``gyr_rad_s`` (N, 3) over the swing."""
    scatter = gyr_rad_s.T @ gyr_rad_s
    vals, vecs = np.linalg.eigh(scatter)
    axis = vecs[:, 2]
    theta = np.cumsum(gyr_rad_s @ axis) * dt
    k = int(np.argmax(np.abs(theta)))
    if theta[k] < 0.0:
        axis, theta = -axis, -theta
    wobble = math.degrees(math.atan(math.sqrt(max(vals[0] + vals[1], 0.0) / max(vals[2], 1e-30))))
    return SwingAxis(
        axis=axis,
        wobble_deg=wobble,
        peak_rate_rad_s=float(np.max(np.linalg.norm(gyr_rad_s, axis=1))),
        amplitude_deg=float(np.degrees(theta[k])),
    )


def sensor_to_segment(up: Array, outgoing_axis: Array, side: str) -> Array:
    """Quaternion taking sensor vectors to the segment (= GB at the still pose) frame.

    ``up`` (3,) the up direction and ``outgoing_axis`` (3,) the swing axis, both in sensor
    axes; abduction is about +x_GB for the right arm and −x_GB for the left.
    """
    z = up / np.linalg.norm(up)
    a = outgoing_axis if side == "right" else -outgoing_axis
    x = a - (a @ z) * z
    nx = float(np.linalg.norm(x))
    if nx < 1e-6:
        raise CalibrationError("the swing axis is vertical: swing the arm up to the side")
    x = x / nx
    y = np.cross(z, x)
    r_seg_sensor = np.stack([x, y, z])  # rows: GB axes in sensor coordinates
    q: Array = qt.from_matrix(r_seg_sensor)
    return q


def axis_tilt_deg(up: Array, axis: Array) -> float:
    """Angle (deg) of the swing axis from the horizontal plane (0 for a vertical swing plane)."""
    return math.degrees(math.asin(min(1.0, abs(float(axis @ up)) / float(np.linalg.norm(up)))))


@dataclass(frozen=True)
class LeverArmFit:
    """Shoulder-to-sensor vector from the rigid-body relation (see module doc).

    ``r_m`` (3,) in sensor axes; ``residual_rms_m_s2`` RMS of |f − g·u − A r| over the swing;
    ``signal_rms_m_s2`` RMS of |f − g·u| (what the model has to explain); ``std_m`` (3,)
    standard errors of r; ``n`` samples used.
    """

    r_m: Array
    residual_rms_m_s2: float
    signal_rms_m_s2: float
    std_m: Array
    n: int

    @property
    def relative_residual(self) -> float:
        return self.residual_rms_m_s2 / max(self.signal_rms_m_s2, 1e-9)

    @property
    def radius_m(self) -> float:
        return float(np.linalg.norm(self.r_m))

    @property
    def radius_std_m(self) -> float:
        """Standard error of |r| (the error along r)."""
        u = self.r_m / max(self.radius_m, 1e-9)
        return float(np.sqrt(np.sum((u * self.std_m) ** 2)))


def _skew(v: Array) -> Array:
    """Cross-product matrices [v]× (N, 3, 3) of vectors (N, 3)."""
    z = np.zeros(len(v))
    x, y, w = v[:, 0], v[:, 1], v[:, 2]
    out: Array = np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )
    return out


def fit_lever_arm(
    acc: Array,
    gyr_unbiased: Array,
    up0: Array,
    gravity_m_s2: float,
    dt: float,
    *,
    smooth_s: float = 0.1,
    huber_k: float = 1.5,
    iterations: int = 15,
) -> LeverArmFit:
    """Solve f − g·u = ([ω̇]× + [ω]×²)·r for r by Huber IRLS (module doc).

    ``acc`` (N, 3) m/s² and ``gyr_unbiased`` (N, 3) rad/s over the swing, starting at the
    last still-pose sample where the up direction is ``up0``.
    """
    if len(acc) < 20:
        raise CalibrationError("the swing is too short to estimate the lengths")
    up = up_direction_track(gyr_unbiased, dt, up0)
    omega, omega_dot = smooth_and_derivative(gyr_unbiased, dt, smooth_s)
    f_s, _ = smooth_and_derivative(acc, dt, smooth_s)
    sk_w = _skew(omega)
    a_mat = _skew(omega_dot) + sk_w @ sk_w
    b = f_s - gravity_m_s2 * up
    weights = np.ones(len(b))
    r = np.zeros(3)
    e = np.linalg.norm(b, axis=1)
    for _ in range(iterations):
        m = np.einsum("n,nij,nik->jk", weights, a_mat, a_mat)
        v = np.einsum("n,nij,ni->j", weights, a_mat, b)
        r = np.linalg.solve(m, v)
        e = np.linalg.norm(b - a_mat @ r, axis=1)
        scale = 1.4826 * float(np.median(e)) + 1e-9
        weights = np.where(e <= huber_k * scale, 1.0, huber_k * scale / np.maximum(e, 1e-12))
    m = np.einsum("nij,nik->jk", a_mat, a_mat)
    sigma2 = float(np.sum(e**2)) / max(3 * len(b) - 3, 1)
    std = np.sqrt(np.diag(sigma2 * np.linalg.inv(m)))
    return LeverArmFit(
        r_m=r,
        residual_rms_m_s2=float(np.sqrt(np.mean(e**2))),
        signal_rms_m_s2=float(np.sqrt(np.mean(np.sum(b**2, axis=1)))),
        std_m=std,
        n=len(b),
    )
