"""The unconstrained baseline: a Mahony-like complementary quaternion filter.

Like the thesis's baseline: the gyroscope is integrated, and fixed gains pull the
estimate toward the accelerometer's inclination (proportional + integral, the integral
being a gyro-bias estimate) and toward the magnetometer's heading (heading only, so a
disturbed field never tilts the estimate). The first usable sample initialises the
orientation by TRIAD (or from gravity alone in 6D).

Kinematics: ``dq_ES/dt = ½ q_ES ⊗ (0, ω)`` with ``ω = gyr − b + k_acc·e_acc + e_mag``,
``e_acc = f̂ × (R_ESᵀ e_z)`` (measured up × estimated up, sensor axes) and
``e_mag = R_ESᵀ (0, 0, k_mag·ψ)`` with ψ (rad) the heading of the horizontal field
away from north; the bias follows ``db/dt = −k_bias·e_acc``. The accelerometer gain
fades while the specific force norm differs from gravity (linear acceleration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core.filters._vqf_kernel import _jit, _qmul, _qrot, _qrot_inv
from threedarm_gui.core.filters.base import as_samples, check_ts

Array = NDArray[np.float64]

# coefficient layout
_C_TS, _C_K_ACC, _C_K_MAG, _C_K_BIAS, _C_G, _C_ACC_TOL, _C_BIAS_CLIP = range(7)
# state layout: q (4), bias (3), initialised flag
_S_Q, _S_BIAS, _S_INIT = 0, 4, 7
_N_STATE = 8


@dataclass(frozen=True, slots=True)
class ComplementaryParams:
    """Fixed gains (rad/s per unit error; 1/gain ≈ time constant in s)."""

    k_acc: float = 0.5  # inclination correction, ≈ 2 s
    k_mag: float = 0.1  # heading correction, ≈ 10 s
    k_bias: float = 0.005  # integral (gyro-bias) gain; 0 disables the bias estimate
    gravity_mps2: float = 9.81
    acc_tolerance_mps2: float = 1.0  # |‖f‖ − g| at which the acc gain has halved
    bias_clip_dps: float = 2.0  # the bias estimate stays within ± this


@dataclass(slots=True)
class ComplementaryState:
    """``x`` = [q_ES (4), gyro bias rad/s (3), initialised (0/1)]."""

    x: Array = field(default_factory=lambda: ComplementaryState.initial_vector())

    @staticmethod
    def initial_vector() -> Array:
        x = np.zeros(_N_STATE)
        x[_S_Q] = 1.0
        return x

    @property
    def quat(self) -> Array:
        return self.x[_S_Q : _S_Q + 4].copy()

    @property
    def bias_rad_s(self) -> Array:
        return self.x[_S_BIAS : _S_BIAS + 3].copy()


@_jit
def _init_quat(acc: Array, mag: Array, use_mag: bool) -> Array:
    """q_ES from one sample: gravity (and the field for heading) by TRIAD."""
    up = acc / math.sqrt(np.sum(acc * acc))
    # Rotation taking sensor "up" to earth z: axis up × z, the shortest way.
    qw = math.sqrt(max((up[2] + 1.0) / 2.0, 0.0))
    q = np.zeros(4)
    if qw > 1e-6:
        q[0] = qw
        q[1] = 0.5 * up[1] / qw
        q[2] = -0.5 * up[0] / qw
    else:
        q[1] = 1.0
    if use_mag:
        h = _qrot(q, mag)
        psi = math.atan2(h[0], h[1])
        rz = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        q = _qmul(rz, q)
    return q


@_jit
def _run(
    c: Array, s: Array, gyr: Array, acc: Array, mag: Array, use_mag: bool, out_q: Array
) -> None:
    ts = c[_C_TS]
    for i in range(gyr.shape[0]):
        g = gyr[i].copy()
        a = acc[i].copy()
        m = mag[i].copy()
        acc_ok = bool(np.all(np.isfinite(a))) and np.sum(a * a) > 0.0
        mag_ok = use_mag and bool(np.all(np.isfinite(m))) and np.sum(m * m) > 0.0
        if s[_S_INIT] == 0.0:
            if acc_ok and (mag_ok or not use_mag):
                s[_S_Q : _S_Q + 4] = _init_quat(a, m, use_mag)
                s[_S_INIT] = 1.0
            out_q[i] = s[_S_Q : _S_Q + 4]
            continue
        if not np.all(np.isfinite(g)):
            out_q[i] = s[_S_Q : _S_Q + 4]
            continue
        q = s[_S_Q : _S_Q + 4].copy()
        w = g - s[_S_BIAS : _S_BIAS + 3]
        if acc_ok:
            an = math.sqrt(np.sum(a * a))
            up_meas = a / an
            up_est = _qrot_inv(q, np.array([0.0, 0.0, 1.0]))
            e = np.cross(up_meas, up_est)
            # Trust the accelerometer less while it also measures linear acceleration.
            dev = (an - c[_C_G]) / c[_C_ACC_TOL]
            k = c[_C_K_ACC] / (1.0 + dev * dev)
            w += k * e
            clip = c[_C_BIAS_CLIP]
            for j in range(3):
                b = s[_S_BIAS + j] - c[_C_K_BIAS] * (k / c[_C_K_ACC]) * e[j] * ts
                s[_S_BIAS + j] = min(max(b, -clip), clip)
        if mag_ok:
            h = _qrot(q, m)
            if h[0] * h[0] + h[1] * h[1] > 0.0:
                psi = math.atan2(h[0], h[1])
                w += _qrot_inv(q, np.array([0.0, 0.0, c[_C_K_MAG] * psi]))
        wn = math.sqrt(np.sum(w * w))
        if wn > 1e-15:
            half = 0.5 * wn * ts
            kk = math.sin(half) / wn
            dq = np.array([math.cos(half), kk * w[0], kk * w[1], kk * w[2]])
            q = _qmul(q, dq)
        q /= math.sqrt(np.sum(q * q))
        s[_S_Q : _S_Q + 4] = q
        out_q[i] = q


class ComplementaryFilter:
    """``ComplementaryFilter(ts, use_mag=True, params=ComplementaryParams())``."""

    name = "complementary"

    def __init__(
        self, ts: float, use_mag: bool = True, params: ComplementaryParams | None = None
    ) -> None:
        self._ts = check_ts(ts)
        self._use_mag = bool(use_mag)
        self.params = params if params is not None else ComplementaryParams()
        p = self.params
        self.coeffs = np.array(
            [
                self._ts,
                p.k_acc,
                p.k_mag,
                p.k_bias,
                p.gravity_mps2,
                p.acc_tolerance_mps2,
                math.radians(p.bias_clip_dps),
            ]
        )
        self.state = ComplementaryState()

    @property
    def ts(self) -> float:
        return self._ts

    @property
    def use_mag(self) -> bool:
        return self._use_mag

    def reset(self) -> None:
        self.state = ComplementaryState()

    def step(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> Array:
        """One sample (each (3,)) → ``q_ES`` (4,)."""
        g = np.reshape(np.asarray(gyr, dtype=np.float64), (1, 3))
        a = np.reshape(np.asarray(acc, dtype=np.float64), (1, 3))
        m = None if mag is None else np.reshape(np.asarray(mag, dtype=np.float64), (1, 3))
        out: Array = self.run(g, a, m)[0]
        return out

    def run(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> Array:
        """N samples (each (N, 3)) → ``q_ES`` (N, 4), continuing from the current state."""
        g = as_samples(gyr, None, "gyr")
        n = g.shape[0]
        a = as_samples(acc, n, "acc")
        if mag is None:
            if self._use_mag:
                raise ValueError("this filter uses the magnetometer: pass mag samples")
            m = np.zeros((n, 3))
        else:
            m = as_samples(mag, n, "mag")
        q = np.empty((n, 4))
        _run(self.coeffs, self.state.x, g, a, m, self._use_mag, q)
        return q
