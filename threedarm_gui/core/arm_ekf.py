"""The constrained two-segment EKF of thesis 3.5.2 / appendix B, derived again and corrected.

State ``x = [q_U, q_L]`` (8,): the upper-arm and forearm segment orientations in GB
(scalar-first unit quaternions, ``q_GB_seg``). Corrections against the thesis (see
``docs/thesis-corrections.md`` for the derivations and the tests that check them):

* **Process model** ``q_{k+1} = q_k ⊗ exp(½ ω_k Δt)`` with ω the *body-frame* gyro rate
  (eq. 3.17–3.21 rotated ω into GB first, which is wrong for right multiplication). The
  model is linear in the state, so ``F`` is exact: the 4×4 matrix of right multiplication by
  ``exp(½ ω Δt)``, whose first-order form is ``I + ½Δt Ω(ω)`` (B.15 has ``1Δt`` on the
  diagonal).
* **Process noise** ``Q = ¼ Ξ(q) Σ_θ Ξ(q)ᵀ`` with ``Σ_θ = (σ_g² Δt + (σ_b Δt)²) I``: gyro
  noise density σ_g and residual bias σ_b (B.25 sets ``Q = 0`` and the filter stops
  listening to measurements).
* **Measurements** are TRIAD quaternions (thesis 3.22), hemisphere-aligned with the
  prediction (``q`` and ``−q`` are the same rotation), with a noise that grows with the
  non-gravitational acceleration left in the accelerometer.
* **The elbow constraint** is ``h(x) = Y_U · Z_L = 0``: the upper arm's flexion axis is
  perpendicular to the forearm's long axis for any flexion and pronation. The thesis's
  ``Y_L · Z_U`` equals ``sin(flexion)·sin(pronation)`` and is violated in normal use. It is
  a scalar pseudo-measurement with small variance, not a state (eq. 3.19's ``ẋ8 = x8``).
* **Initial state** from the first TRIAD solution, ``P0`` sized 8×8.

Beyond the thesis: the accelerometer can be compensated for the arm's own motion
(``compensate_acceleration``): with the shoulder as a fixed pivot, the sensor's acceleration
in its segment frame is ``ω̇×r + ω×(ω×r)`` (plus the elbow's, for the forearm), which is
removed before TRIAD; and the magnetometer is used only while its norm and dip match the
still pose (otherwise TRIAD gets the predicted field, so a disturbance cannot pull the
heading). Both are measured in ``benchmarks/bench_accuracy.py``.

The same numba kernel :func:`ekf_step` serves the streaming path (one call per sample) and
the batch path (:func:`ekf_run`, a compiled loop over it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

GRAVITY_M_S2 = 9.81

# Indices into the parameter vector handed to the kernel (numba wants flat arrays).
P_GYRO_NOISE, P_BIAS_SIGMA, P_SIGMA_Q, P_SIGMA_C, P_ACC_TOL, P_GYR_TOL = range(6)
P_MAG_NORM_TOL, P_MAG_DIP_TOL, P_USE_CONSTRAINT, P_COMPENSATE, P_USE_MAG = range(6, 11)
P_LP_B0, P_LP_B1, P_LP_A1, P_USE_LP, P_P0, P_SIGMA_H = range(11, 17)
P_HI_TAU, P_HI_EXCITATION, P_USE_HI = range(17, 20)
N_PARAMS = 20

# Calibration vector layout: q_enu_gb(4) s2s_U(4) s2s_L(4) bias_U(3) bias_L(3) r_U(3)
# r_L(3) elbow_U(3) mag_norm(U, L) dip(U, L)
C_QGB, C_S2S_U, C_S2S_L, C_BIAS_U, C_BIAS_L = 0, 4, 8, 12, 15
C_R_U, C_R_L, C_ELBOW, C_MAG_NORM, C_MAG_DIP = 18, 21, 24, 27, 29
# GB as the forearm sensor's magnetometer sees it (its hard iron turns its heading).
C_QGB_L = 31
# Still-pose mean specific force and field of each sensor (sensor axes), and whether known.
C_STILL_F, C_STILL_M, C_HAS_STILL = 35, 41, 47
N_CALIB = 48

# Auxiliary state: prev ω_U(3) prev ω_L(3), low-pass x_prev/y_prev for each segment (12),
# initialised flag, last constraint value, last mag-used flags (2)
A_PREV_W_U, A_PREV_W_L, A_LP = 0, 3, 6
A_INIT, A_CONSTRAINT, A_MAG_U, A_MAG_L = 18, 19, 20, 21
# Magnetic references each sensor uses, updated as its hard iron becomes known: GB as the
# sensor's magnetometer sees it (4 each), field norm and dip (1 each), hard iron (3 each),
# and the sphere-fit normal equations (4×4 + 4 each), a step counter.
A_QGB, A_REF_NORM, A_REF_DIP, A_HARD_IRON = 22, 30, 32, 34
A_FIT_S, A_FIT_G, A_FIT_COUNT, A_HI_VALID = 40, 72, 80, 81
N_AUX = 83


@dataclass(frozen=True)
class ArmEkfParams:
    """Tuning of the constrained EKF (defaults tuned on the simulator, see benchmarks).

    ``gyro_noise_rad_s_sqrt_hz``: gyroscope white-noise density; ``bias_sigma_rad_s``:
    residual bias left after the still-pose estimate; ``sigma_quat``: TRIAD quaternion noise
    (dimensionless, ≈ half the angle in rad) at rest; ``sigma_constraint``: allowed elbow
    abduction (the dot product, ≈ the angle in rad); ``acc_tolerance_m_s2`` and
    ``gyr_tolerance_rad_s``: how fast the TRIAD noise grows with residual acceleration and
    rotation rate; ``mag_norm_tolerance`` (fraction) and ``mag_dip_tolerance_rad``: field
    accepted as undisturbed; ``lowpass_hz``: thesis 3.3.1 low-pass on the accelerometer (None
    = off).
    """

    gyro_noise_rad_s_sqrt_hz: float = 0.0003
    bias_sigma_rad_s: float = 0.002
    sigma_quat: float = 0.005
    sigma_constraint: float = 0.05
    acc_tolerance_m_s2: float = 0.3
    gyr_tolerance_rad_s: float = 1.0
    mag_norm_tolerance: float = 0.12
    mag_dip_tolerance_rad: float = math.radians(6.0)
    use_constraint: bool = True
    compensate_acceleration: bool = True
    use_magnetometer: bool = True
    lowpass_hz: float | None = None
    p0: float = 0.01
    sigma_heading: float = 0.01
    estimate_hard_iron: bool = True
    hard_iron_tau_s: float = 120.0
    hard_iron_min_spread: float = 0.2

    def vector(self, rate_hz: float) -> Array:
        """The flat parameter vector the kernel reads."""
        from threedarm_gui.core.preprocess import FirstOrderLowPass

        v = np.zeros(N_PARAMS)
        v[P_GYRO_NOISE] = self.gyro_noise_rad_s_sqrt_hz
        v[P_BIAS_SIGMA] = self.bias_sigma_rad_s
        v[P_SIGMA_Q] = self.sigma_quat
        v[P_SIGMA_C] = self.sigma_constraint
        v[P_ACC_TOL] = self.acc_tolerance_m_s2
        v[P_GYR_TOL] = self.gyr_tolerance_rad_s
        v[P_MAG_NORM_TOL] = self.mag_norm_tolerance
        v[P_MAG_DIP_TOL] = self.mag_dip_tolerance_rad
        v[P_USE_CONSTRAINT] = float(self.use_constraint)
        v[P_COMPENSATE] = float(self.compensate_acceleration)
        v[P_USE_MAG] = float(self.use_magnetometer)
        if self.lowpass_hz is not None:
            lp = FirstOrderLowPass.design(self.lowpass_hz, rate_hz)
            v[P_LP_B0], v[P_LP_B1], v[P_LP_A1], v[P_USE_LP] = lp.b0, lp.b1, lp.a1, 1.0
        v[P_P0] = self.p0
        v[P_SIGMA_H] = self.sigma_heading
        v[P_HI_TAU] = self.hard_iron_tau_s
        v[P_HI_EXCITATION] = self.hard_iron_min_spread
        v[P_USE_HI] = float(self.estimate_hard_iron)
        return v


# ---------------------------------------------------------------- small compiled helpers


@numba.njit(cache=True)
def _qmul(a: Array, b: Array) -> Array:
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@numba.njit(cache=True)
def _qconj(a: Array) -> Array:
    return np.array([a[0], -a[1], -a[2], -a[3]])


@numba.njit(cache=True)
def _rotmat(q: Array) -> Array:
    w, x, y, z = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return r


@numba.njit(cache=True)
def _cross(a: Array, b: Array) -> Array:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@numba.njit(cache=True)
def _norm3(a: Array) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@numba.njit(cache=True)
def _mat_to_quat(m: Array) -> Array:
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (m[2, 1] - m[1, 2]) / s
        q[2] = (m[0, 2] - m[2, 0]) / s
        q[3] = (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q[0] = (m[2, 1] - m[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (m[0, 1] + m[1, 0]) / s
        q[3] = (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q[0] = (m[0, 2] - m[2, 0]) / s
        q[1] = (m[0, 1] + m[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q[0] = (m[1, 0] - m[0, 1]) / s
        q[1] = (m[0, 2] + m[2, 0]) / s
        q[2] = (m[1, 2] + m[2, 1]) / s
        q[3] = 0.25 * s
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@numba.njit(cache=True)
def triad_kernel(f: Array, m: Array) -> Array:
    """Compiled TRIAD (same as :func:`threedarm_gui.core.triad.triad_quaternion`)."""
    t1 = f / _norm3(f)
    c = _cross(f, m)
    t2 = c / _norm3(c)
    t3 = _cross(t1, t2)
    # R = [r1 r2 r3][t1 t2 t3]^T with r1 = up, r2 = west, r3 = south.
    r = np.empty((3, 3))
    for j in range(3):
        r[0, j] = -t2[j]
        r[1, j] = -t3[j]
        r[2, j] = t1[j]
    return _mat_to_quat(r)


@numba.njit(cache=True)
def _right_mult_matrix(d: Array) -> Array:
    """F with ``q ⊗ d = F @ q``."""
    w, x, y, z = d[0], d[1], d[2], d[3]
    f = np.empty((4, 4))
    f[0, 0], f[0, 1], f[0, 2], f[0, 3] = w, -x, -y, -z
    f[1, 0], f[1, 1], f[1, 2], f[1, 3] = x, w, z, -y
    f[2, 0], f[2, 1], f[2, 2], f[2, 3] = y, -z, w, x
    f[3, 0], f[3, 1], f[3, 2], f[3, 3] = z, y, -x, w
    return f


@numba.njit(cache=True)
def _xi(q: Array) -> Array:
    """Ξ(q) with ``q ⊗ (0, v) = Ξ(q) @ v``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    m = np.empty((4, 3))
    m[0, 0], m[0, 1], m[0, 2] = -x, -y, -z
    m[1, 0], m[1, 1], m[1, 2] = w, -z, y
    m[2, 0], m[2, 1], m[2, 2] = z, w, -x
    m[3, 0], m[3, 1], m[3, 2] = -y, x, w
    return m


@numba.njit(cache=True)
def _expq(w: Array, dt: float) -> Array:
    """exp(½ ω Δt) as a unit quaternion."""
    ang = _norm3(w) * dt
    d = np.empty(4)
    if ang < 1e-10:
        d[0] = 1.0
        d[1], d[2], d[3] = 0.5 * dt * w[0], 0.5 * dt * w[1], 0.5 * dt * w[2]
    else:
        s = math.sin(0.5 * ang) / _norm3(w)
        d[0] = math.cos(0.5 * ang)
        d[1], d[2], d[3] = s * w[0], s * w[1], s * w[2]
    return d


@numba.njit(cache=True)
def constraint_and_jacobian(x: Array) -> tuple[float, Array]:
    """``h = Y_U · Z_L`` and ``∂h/∂x`` (8,), for unit quaternions in ``x``."""
    w, a, b, c = x[0], x[1], x[2], x[3]
    yu = np.array([2 * (a * b - w * c), 1 - 2 * (a * a + c * c), 2 * (b * c + w * a)])
    dyu = np.empty((3, 4))  # columns ∂Y/∂w, ∂Y/∂x, ∂Y/∂y, ∂Y/∂z
    dyu[0, 0], dyu[1, 0], dyu[2, 0] = -2 * c, 0.0, 2 * a
    dyu[0, 1], dyu[1, 1], dyu[2, 1] = 2 * b, -4 * a, 2 * w
    dyu[0, 2], dyu[1, 2], dyu[2, 2] = 2 * a, 0.0, 2 * c
    dyu[0, 3], dyu[1, 3], dyu[2, 3] = -2 * w, -4 * c, 2 * b
    w, a, b, c = x[4], x[5], x[6], x[7]
    zl = np.array([2 * (a * c + w * b), 2 * (b * c - w * a), 1 - 2 * (a * a + b * b)])
    dzl = np.empty((3, 4))
    dzl[0, 0], dzl[1, 0], dzl[2, 0] = 2 * b, -2 * a, 0.0
    dzl[0, 1], dzl[1, 1], dzl[2, 1] = 2 * c, -2 * w, -4 * a
    dzl[0, 2], dzl[1, 2], dzl[2, 2] = 2 * w, 2 * c, -4 * b
    dzl[0, 3], dzl[1, 3], dzl[2, 3] = 2 * a, 2 * b, 0.0
    h = yu[0] * zl[0] + yu[1] * zl[1] + yu[2] * zl[2]
    jac = np.empty(8)
    for j in range(4):
        jac[j] = dyu[0, j] * zl[0] + dyu[1, j] * zl[1] + dyu[2, j] * zl[2]
        jac[4 + j] = dzl[0, j] * yu[0] + dzl[1, j] * yu[1] + dzl[2, j] * yu[2]
    return h, jac


@numba.njit(cache=True)
def transition_matrix(w_u: Array, w_l: Array, dt: float) -> Array:
    """The exact 8×8 state transition ``F`` for body rates ``w_u``, ``w_l`` (rad/s)."""
    f = np.zeros((8, 8))
    f[:4, :4] = _right_mult_matrix(_expq(w_u, dt))
    f[4:, 4:] = _right_mult_matrix(_expq(w_l, dt))
    return f


@numba.njit(cache=True)
def _scalar_update(x: Array, p: Array, jac: Array, innov: float, r: float) -> None:
    ph = p @ jac
    s = jac @ ph + r
    k = ph / s
    for i in range(8):
        x[i] += k[i] * innov
    for i in range(8):
        for j in range(8):
            p[i, j] -= k[i] * ph[j]


@numba.njit(cache=True)
def _unit_update(x: Array, p: Array, idx: int, innov: float, r: float) -> None:
    """Scalar update with ``H = e_idx`` (a measured state component), allocation-free."""
    s = p[idx, idx] + r
    for i in range(8):
        x[i] += p[i, idx] / s * innov
    # P ← P − P[:, idx] P[idx, :] / s, using the old column (symmetric P).
    col = np.empty(8)
    for i in range(8):
        col[i] = p[i, idx]
    for i in range(8):
        ki = col[i] / s
        for j in range(8):
            p[i, j] -= ki * col[j]


@numba.njit(cache=True)
def _predict_covariance(p: Array, fu: Array, fl: Array, q: Array) -> None:
    """``P ← F P Fᵀ + Q`` for block-diagonal ``F = diag(fu, fl)`` (4×4 blocks), in place."""
    t = np.empty((8, 8))
    for i in range(8):
        b = 0 if i < 4 else 4
        f = fu if i < 4 else fl
        for j in range(8):
            acc = 0.0
            for k in range(4):
                acc += f[i - b, k] * p[b + k, j]
            t[i, j] = acc
    for i in range(8):
        for j in range(8):
            b = 0 if j < 4 else 4
            f = fu if j < 4 else fl
            acc = 0.0
            for k in range(4):
                acc += t[i, b + k] * f[j - b, k]
            p[i, j] = acc + q[i, j]


@numba.njit(cache=True)
def _segment_inputs(
    acc: Array, gyr: Array, mag: Array, s2s: Array, bias: Array
) -> tuple[Array, Array, Array]:
    r = _rotmat(s2s)
    return r @ acc, r @ (gyr - bias), r @ mag


@numba.njit(cache=True)
def _measure(
    f: Array,
    m: Array,
    q_pred_gb: Array,
    q_enu_gb: Array,
    aux: Array,
    params: Array,
    k: int,
    tilt_only: bool,
) -> tuple[Array, bool]:
    """TRIAD measurement ``q_GB_seg`` of segment ``k`` (0 upper, 1 lower) from segment-frame
    f and m, with magnetic gating against that sensor's still-pose field. ``tilt_only``
    replaces the field by the predicted one, so the measurement carries inclination only."""
    use_mag = params[P_USE_MAG] > 0.5 and not tilt_only
    mnorm = _norm3(m)
    ref_norm = aux[A_REF_NORM + k]
    if use_mag and ref_norm > 0.0:
        up = f / _norm3(f)
        dip = math.asin(max(-1.0, min(1.0, -(m[0] * up[0] + m[1] * up[1] + m[2] * up[2]) / mnorm)))
        if (
            abs(mnorm / ref_norm - 1.0) > params[P_MAG_NORM_TOL]
            or abs(dip - aux[A_REF_DIP + k]) > params[P_MAG_DIP_TOL]
        ):
            use_mag = False
    q_enu_seg_pred = _qmul(q_enu_gb, q_pred_gb)
    if not use_mag:
        # Field predicted from the current estimate: TRIAD then measures inclination only.
        m_enu = np.array([0.0, 1.0, -1.0])
        m = _rotmat(q_enu_seg_pred).T @ m_enu
    q_enu_seg = triad_kernel(f, m)
    z = _qmul(_qconj(q_enu_gb), q_enu_seg)
    if z[0] * q_pred_gb[0] + z[1] * q_pred_gb[1] + z[2] * q_pred_gb[2] + z[3] * q_pred_gb[3] < 0:
        z = -z
    return z, use_mag


@numba.njit(cache=True)
def _hard_iron_accumulate(aux: Array, params: Array, dt: float, m: Array, k: int) -> None:
    """Add one field reading ``m`` (µT, sensor axes) of sensor ``k`` to its sphere fit.

    ``|m|² = 2 m·h + c`` is linear in the hard iron ``h`` and ``c``; the normal equations
    decay with time constant ``hard_iron_tau_s`` so the estimate follows slow changes.
    """
    lam = math.exp(-dt / params[P_HI_TAU])
    s0 = A_FIT_S + 16 * k
    g0 = A_FIT_G + 4 * k
    phi = np.array([2.0 * m[0], 2.0 * m[1], 2.0 * m[2], 1.0])
    y = m[0] * m[0] + m[1] * m[1] + m[2] * m[2]
    for i in range(4):
        aux[g0 + i] = lam * aux[g0 + i] + phi[i] * y
        for j in range(4):
            aux[s0 + 4 * i + j] = lam * aux[s0 + 4 * i + j] + phi[i] * phi[j]


@numba.njit(cache=True)
def _hard_iron_solve(aux: Array, calib: Array, params: Array) -> None:
    """Solve both sphere fits where the field has been seen from enough directions (spread
    of ``m`` about its mean ≥ ``hard_iron_min_spread`` × |B| along every axis), then re-derive
    that sensor's magnetic references."""
    for kk in range(2):
        s_ = aux[A_FIT_S + 16 * kk : A_FIT_S + 16 * kk + 16].reshape(4, 4).copy()
        g = aux[A_FIT_G + 4 * kk : A_FIT_G + 4 * kk + 4].copy()
        w = s_[3, 3]
        if w <= 0.0:
            continue
        mean = s_[:3, 3] / (2.0 * w)
        cov = s_[:3, :3] / (4.0 * w) - np.outer(mean, mean)
        ref = calib[C_MAG_NORM + kk]
        if ref <= 0.0 or np.linalg.eigvalsh(cov)[0] < (params[P_HI_EXCITATION] * ref) ** 2:
            continue
        sol = np.linalg.solve(s_, g)
        h = sol[:3]
        radius2 = sol[3] + h[0] * h[0] + h[1] * h[1] + h[2] * h[2]
        if radius2 <= 0.0 or abs(math.sqrt(radius2) / ref - 1.0) > 0.5:
            continue
        aux[A_HARD_IRON + 3 * kk : A_HARD_IRON + 3 * kk + 3] = h
        aux[A_HI_VALID + kk] = 1.0
        _rederive_references(aux, calib, kk)


@numba.njit(cache=True)
def _rederive_references(aux: Array, calib: Array, k: int) -> None:
    """GB as sensor ``k``'s magnetometer sees it, and the field's norm and dip, from the
    still-pose readings with the current hard iron removed (at the still pose the segment is
    aligned with GB by definition)."""
    s2s = calib[C_S2S_U + 4 * k : C_S2S_U + 4 * k + 4]
    r = _rotmat(s2s)
    f = r @ calib[C_STILL_F + 3 * k : C_STILL_F + 3 * k + 3]
    m = r @ (
        calib[C_STILL_M + 3 * k : C_STILL_M + 3 * k + 3]
        - aux[A_HARD_IRON + 3 * k : A_HARD_IRON + 3 * k + 3]
    )
    aux[A_QGB + 4 * k : A_QGB + 4 * k + 4] = triad_kernel(f, m)
    mn = _norm3(m)
    up = f / _norm3(f)
    aux[A_REF_NORM + k] = mn
    aux[A_REF_DIP + k] = math.asin(-(m[0] * up[0] + m[1] * up[1] + m[2] * up[2]) / mn)


@numba.njit(cache=True)
def ekf_step(
    x: Array,
    p: Array,
    aux: Array,
    dt: float,
    acc_u: Array,
    gyr_u: Array,
    mag_u: Array,
    acc_l: Array,
    gyr_l: Array,
    mag_l: Array,
    calib: Array,
    params: Array,
) -> None:
    """One EKF cycle in place: predict with the gyros over ``dt`` (s), update with TRIAD and
    the elbow constraint. Inputs are raw sensor-frame readings (m/s², rad/s, µT)."""
    if aux[A_INIT] < 0.5:
        aux[A_QGB : A_QGB + 4] = calib[C_QGB : C_QGB + 4]
        aux[A_QGB + 4 : A_QGB + 8] = calib[C_QGB_L : C_QGB_L + 4]
        for k in range(2):
            aux[A_REF_NORM + k] = calib[C_MAG_NORM + k]
            aux[A_REF_DIP + k] = calib[C_MAG_DIP + k]
    if params[P_USE_HI] > 0.5 and calib[C_HAS_STILL] > 0.5 and dt > 0.0:
        _hard_iron_accumulate(aux, params, dt, mag_u, 0)
        _hard_iron_accumulate(aux, params, dt, mag_l, 1)
        aux[A_FIT_COUNT] += 1.0
        if aux[A_FIT_COUNT] >= 50.0:
            aux[A_FIT_COUNT] = 0.0
            _hard_iron_solve(aux, calib, params)
    q_enu_gb = aux[A_QGB : A_QGB + 4].copy()
    q_enu_gb_l = aux[A_QGB + 4 : A_QGB + 8].copy()
    f_u, w_u, m_u = _segment_inputs(
        acc_u, gyr_u, mag_u - aux[A_HARD_IRON : A_HARD_IRON + 3],
        calib[C_S2S_U : C_S2S_U + 4], calib[C_BIAS_U : C_BIAS_U + 3],
    )  # fmt: skip
    f_l, w_l, m_l = _segment_inputs(
        acc_l, gyr_l, mag_l - aux[A_HARD_IRON + 3 : A_HARD_IRON + 6],
        calib[C_S2S_L : C_S2S_L + 4], calib[C_BIAS_L : C_BIAS_L + 3],
    )  # fmt: skip
    if aux[A_INIT] < 0.5:
        # Initial state from the first TRIAD solution (thesis App. B had 8 entries for 9
        # states), inclination only: recordings start in the calibration pose, whose heading
        # is GB's by definition and known far better (averaged) than from one noisy sample.
        ident = np.array([1.0, 0.0, 0.0, 0.0])
        x[:4], _ = _measure(f_u, m_u, ident, q_enu_gb, aux, params, 0, True)
        x[4:], _ = _measure(f_l, m_l, ident, q_enu_gb_l, aux, params, 1, True)
        p[:, :] = 0.0
        for i in range(8):
            p[i, i] = params[P_P0]
        aux[A_PREV_W_U : A_PREV_W_U + 3] = w_u
        aux[A_PREV_W_L : A_PREV_W_L + 3] = w_l
        for k in range(2):
            base = A_LP + 6 * k
            src = f_u if k == 0 else f_l
            aux[base : base + 3] = src
            aux[base + 3 : base + 6] = src
        aux[A_INIT] = 1.0
        return

    # ---- predict: q ← q ⊗ exp(½ω dt), P ← F P Fᵀ + Q
    fu = _right_mult_matrix(_expq(w_u, dt))
    fl = _right_mult_matrix(_expq(w_l, dt))
    x[:4] = fu @ x[:4]
    x[4:] = fl @ x[4:]
    sig_theta = params[P_GYRO_NOISE] ** 2 * dt + (params[P_BIAS_SIGMA] * dt) ** 2
    q = np.zeros((8, 8))
    xi_u = _xi(x[:4])
    xi_l = _xi(x[4:])
    q[:4, :4] = 0.25 * sig_theta * (xi_u @ xi_u.T)
    q[4:, 4:] = 0.25 * sig_theta * (xi_l @ xi_l.T)
    _predict_covariance(p, fu, fl, q)

    # ---- remove the arm's own acceleration from the accelerometers (fixed shoulder pivot)
    if params[P_COMPENSATE] > 0.5 and dt > 0.0:
        dw_u = (w_u - aux[A_PREV_W_U : A_PREV_W_U + 3]) / dt
        dw_l = (w_l - aux[A_PREV_W_L : A_PREV_W_L + 3]) / dt
        r_u = calib[C_R_U : C_R_U + 3]
        r_l = calib[C_R_L : C_R_L + 3]
        e_u = calib[C_ELBOW : C_ELBOW + 3]
        a_u = _cross(dw_u, r_u) + _cross(w_u, _cross(w_u, r_u))
        a_e = _cross(dw_u, e_u) + _cross(w_u, _cross(w_u, e_u))
        # Elbow acceleration from the upper-arm frame into the forearm frame.
        a_e_l = _rotmat(x[4:]).T @ (_rotmat(x[:4]) @ a_e)
        a_l = a_e_l + _cross(dw_l, r_l) + _cross(w_l, _cross(w_l, r_l))
        f_u = f_u - a_u
        f_l = f_l - a_l
    aux[A_PREV_W_U : A_PREV_W_U + 3] = w_u
    aux[A_PREV_W_L : A_PREV_W_L + 3] = w_l

    if params[P_USE_LP] > 0.5:
        for k in range(2):
            base = A_LP + 6 * k
            src = f_u if k == 0 else f_l
            y = params[P_LP_B0] * src + params[P_LP_B1] * aux[base : base + 3]
            y -= params[P_LP_A1] * aux[base + 3 : base + 6]
            aux[base : base + 3] = src
            aux[base + 3 : base + 6] = y
            if k == 0:
                f_u = y
            else:
                f_l = y

    # ---- TRIAD measurements, noise inflated by residual acceleration and rotation rate
    for k in range(2):
        fk = f_u if k == 0 else f_l
        mk = m_u if k == 0 else m_l
        wk = w_u if k == 0 else w_l
        fn = _norm3(fk)
        if fn < 1.0 or _norm3(_cross(fk, mk)) < 1e-6 * fn * _norm3(mk):
            continue  # free fall or field along gravity: no usable measurement
        dev = abs(fn - GRAVITY_M_S2) / params[P_ACC_TOL]
        rate = _norm3(wk) / params[P_GYR_TOL]
        inflate = 1.0 + dev * dev + rate * rate
        # Inclination from the accelerometer (fast), heading from the magnetometer (slow:
        # uncalibrated hard iron and disturbances make it the less reliable direction).
        qg = q_enu_gb if k == 0 else q_enu_gb_l
        z, _ = _measure(fk, mk, x[4 * k : 4 * k + 4], qg, aux, params, k, True)
        r = params[P_SIGMA_Q] ** 2 * inflate
        for i in range(4):
            _unit_update(x, p, 4 * k + i, z[i] - x[4 * k + i], r)
        z, used = _measure(fk, mk, x[4 * k : 4 * k + 4], qg, aux, params, k, False)
        aux[A_MAG_U + k] = 1.0 if used else 0.0
        if used:
            r = params[P_SIGMA_H] ** 2 * inflate
            if params[P_USE_HI] > 0.5 and calib[C_HAS_STILL] > 0.5 and aux[A_HI_VALID + k] < 0.5:
                r *= 900.0  # hard iron not known yet: the field's direction is only roughly right
            for i in range(4):
                _unit_update(x, p, 4 * k + i, z[i] - x[4 * k + i], r)

    # ---- elbow constraint Y_U · Z_L = 0 as a pseudo-measurement
    if params[P_USE_CONSTRAINT] > 0.5:
        h, jac = constraint_and_jacobian(x)
        _scalar_update(x, p, jac, -h, params[P_SIGMA_C] ** 2)
        aux[A_CONSTRAINT] = h

    # ---- renormalise (the additive update leaves the unit sphere slightly)
    for k in range(2):
        n = math.sqrt(np.sum(x[4 * k : 4 * k + 4] ** 2))
        x[4 * k : 4 * k + 4] /= n


@numba.njit(cache=True)
def ekf_run(
    x: Array,
    p: Array,
    aux: Array,
    t: Array,
    acc_u: Array,
    gyr_u: Array,
    mag_u: Array,
    acc_l: Array,
    gyr_l: Array,
    mag_l: Array,
    calib: Array,
    params: Array,
    t_prev: float,
    out: Array,
) -> None:
    """Batch: :func:`ekf_step` for every row; writes the state (N, 8) into ``out``."""
    for i in range(t.shape[0]):
        dt = t[i] - t_prev if t_prev == t_prev else 0.0
        ekf_step(
            x, p, aux, dt, acc_u[i], gyr_u[i], mag_u[i], acc_l[i], gyr_l[i], mag_l[i], calib, params
        )
        out[i] = x
        t_prev = t[i]


def calibration_vector(calib: object) -> Array:
    from threedarm_gui.core import quaternion as qt

    """Flatten a :class:`~threedarm_gui.core.body_calibration.BodyCalibration` for the kernel."""
    from threedarm_gui.core.body_calibration import BodyCalibration

    assert isinstance(calib, BodyCalibration)
    v = np.zeros(N_CALIB)
    v[C_QGB : C_QGB + 4] = calib.q_enu_gb
    v[C_QGB_L : C_QGB_L + 4] = qt.multiply(
        qt.from_axis_angle([0.0, 0.0, 1.0], calib.lower_heading_offset_rad), calib.q_enu_gb
    )
    v[C_S2S_U : C_S2S_U + 4] = calib.upper_sensor_to_segment
    v[C_S2S_L : C_S2S_L + 4] = calib.lower_sensor_to_segment
    v[C_BIAS_U : C_BIAS_U + 3] = calib.gyro_bias_upper_rad_s
    v[C_BIAS_L : C_BIAS_L + 3] = calib.gyro_bias_lower_rad_s
    v[C_R_U : C_R_U + 3] = calib.upper_offset
    v[C_R_L : C_R_L + 3] = calib.lower_offset
    v[C_ELBOW : C_ELBOW + 3] = (0.0, 0.0, -calib.upper_length_m)
    still = (calib.still_force_upper_m_s2, calib.still_field_upper_uT,
             calib.still_force_lower_m_s2, calib.still_field_lower_uT)  # fmt: skip
    if all(a is not None for a in still):
        v[C_STILL_F : C_STILL_F + 3] = still[0]
        v[C_STILL_M : C_STILL_M + 3] = still[1]
        v[C_STILL_F + 3 : C_STILL_F + 6] = still[2]
        v[C_STILL_M + 3 : C_STILL_M + 6] = still[3]
        v[C_HAS_STILL] = 1.0
    for k, sensor in enumerate(("upper", "lower")):
        norm = float(getattr(calib, f"mag_norm_{sensor}_uT"))
        dip = float(getattr(calib, f"mag_dip_{sensor}_rad"))
        v[C_MAG_NORM + k] = norm if math.isfinite(norm) else 0.0
        v[C_MAG_DIP + k] = dip if math.isfinite(dip) else 0.0
    return v
