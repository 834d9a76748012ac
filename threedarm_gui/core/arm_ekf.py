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

from threedarm_gui.core.ekf_math import (
    Q4,
    V3,
    constraint_gradients,
    q_conj,
    q_dot,
    q_exp,
    q_mul,
    q_normalize,
    q_rotate,
    q_rotate_inv,
    triad,
    v_add,
    v_cross,
    v_dot,
    v_norm,
    v_scale,
    v_sub,
)

Array = NDArray[np.float64]

GRAVITY_M_S2 = 9.81

# Indices into the parameter vector handed to the kernel (numba wants flat arrays).
P_GYRO_NOISE, P_BIAS_SIGMA, P_SIGMA_Q, P_SIGMA_C, P_ACC_TOL, P_GYR_TOL = range(6)
P_MAG_NORM_TOL, P_MAG_DIP_TOL, P_USE_CONSTRAINT, P_COMPENSATE, P_USE_MAG = range(6, 11)
P_LP_B0, P_LP_B1, P_LP_A1, P_USE_LP, P_P0, P_SIGMA_H = range(11, 17)
P_HI_TAU, P_HI_EXCITATION, P_USE_HI, P_NORM_TOL_HI, P_DIP_TOL_HI = range(17, 22)
N_PARAMS = 22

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
    #: Tighter field gates once the hard iron is known (the corrected norm is then steady).
    mag_norm_tolerance_calibrated: float = 0.03
    mag_dip_tolerance_calibrated_rad: float = math.radians(2.5)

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
        v[P_NORM_TOL_HI] = self.mag_norm_tolerance_calibrated
        v[P_DIP_TOL_HI] = self.mag_dip_tolerance_calibrated_rad
        return v


# ---------------------------------------------------------------- compiled kernel

# Scratch space at the end of ``aux`` (so the step allocates nothing): F_U, F_L (16 each),
# T = F P (64), a column, a Jacobian row and P·Hᵀ (8 each).
A_WORK = N_AUX
W_FU, W_FL, W_T, W_COL, W_JAC, W_PH = 0, 16, 32, 96, 104, 112
N_AUX_TOTAL = N_AUX + 120


@numba.njit(cache=True)
def _load3(a: Array, i: int) -> V3:
    return (a[i], a[i + 1], a[i + 2])


@numba.njit(cache=True)
def _load4(a: Array, i: int) -> Q4:
    return (a[i], a[i + 1], a[i + 2], a[i + 3])


@numba.njit(cache=True)
def _store4(a: Array, i: int, q: Q4) -> None:
    a[i], a[i + 1], a[i + 2], a[i + 3] = q[0], q[1], q[2], q[3]


@numba.njit(cache=True)
def _store3(a: Array, i: int, v: V3) -> None:
    a[i], a[i + 1], a[i + 2] = v[0], v[1], v[2]


@numba.njit(cache=True)
def _fill_right_mult(out: Array, o: int, d: Q4) -> None:
    """Row-major 4×4 ``F`` with ``q ⊗ d = F q`` into ``out[o : o + 16]``."""
    w, x, y, z = d
    out[o + 0], out[o + 1], out[o + 2], out[o + 3] = w, -x, -y, -z
    out[o + 4], out[o + 5], out[o + 6], out[o + 7] = x, w, z, -y
    out[o + 8], out[o + 9], out[o + 10], out[o + 11] = y, -z, w, x
    out[o + 12], out[o + 13], out[o + 14], out[o + 15] = z, y, -x, w


@numba.njit(cache=True)
def triad_kernel(f: Array, m: Array) -> Array:
    """Compiled TRIAD on arrays (same as :func:`threedarm_gui.core.triad.triad_quaternion`)."""
    q = triad((f[0], f[1], f[2]), (m[0], m[1], m[2]))
    return np.array([q[0], q[1], q[2], q[3]])


@numba.njit(cache=True)
def _xi(q: Array) -> Array:
    """Ξ(q) with ``q ⊗ (0, v) = Ξ(q) @ v``; note ``Ξ Ξᵀ = I − q qᵀ`` for unit q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    m = np.empty((4, 3))
    m[0, 0], m[0, 1], m[0, 2] = -x, -y, -z
    m[1, 0], m[1, 1], m[1, 2] = w, -z, y
    m[2, 0], m[2, 1], m[2, 2] = z, w, -x
    m[3, 0], m[3, 1], m[3, 2] = -y, x, w
    return m


@numba.njit(cache=True)
def constraint_and_jacobian(x: Array) -> tuple[float, Array]:
    """``h = Y_U · Z_L`` and ``∂h/∂x`` (8,), for unit quaternions in ``x`` (test helper over
    the step's own :func:`~threedarm_gui.core.ekf_math.constraint_gradients`)."""
    h, gu, gl = constraint_gradients(_load4(x, 0), _load4(x, 4))
    jac = np.empty(8)
    for j in range(4):
        jac[j] = gu[j]
        jac[4 + j] = gl[j]
    return h, jac


@numba.njit(cache=True)
def transition_matrix(w_u: Array, w_l: Array, dt: float) -> Array:
    """The exact 8×8 state transition ``F`` for body rates ``w_u``, ``w_l`` (rad/s)."""
    buf = np.zeros(32)
    _fill_right_mult(buf, 0, q_exp((w_u[0], w_u[1], w_u[2]), dt))
    _fill_right_mult(buf, 16, q_exp((w_l[0], w_l[1], w_l[2]), dt))
    f = np.zeros((8, 8))
    for i in range(4):
        for j in range(4):
            f[i, j] = buf[4 * i + j]
            f[4 + i, 4 + j] = buf[16 + 4 * i + j]
    return f


@numba.njit(cache=True)
def _predict_covariance(p: Array, aux: Array, x: Array, sig_theta: float) -> None:
    """``P ← F P Fᵀ + Q`` with block-diagonal F (in the work area) and
    ``Q = ¼ σ_θ (I − q qᵀ)`` per block (``Ξ Ξᵀ = I − q qᵀ``), in place."""
    w0 = A_WORK
    for i in range(8):
        fo = w0 + (W_FU if i < 4 else W_FL) + 4 * (i % 4)
        b = 0 if i < 4 else 4
        for j in range(8):
            acc = 0.0
            for k in range(4):
                acc += aux[fo + k] * p[b + k, j]
            aux[w0 + W_T + 8 * i + j] = acc
    for i in range(8):
        for j in range(8):
            fo = w0 + (W_FU if j < 4 else W_FL) + 4 * (j % 4)
            b = 0 if j < 4 else 4
            acc = 0.0
            for k in range(4):
                acc += aux[w0 + W_T + 8 * i + b + k] * aux[fo + k]
            if (i < 4) == (j < 4):
                acc += 0.25 * sig_theta * ((1.0 if i == j else 0.0) - x[i] * x[j])
            p[i, j] = acc


@numba.njit(cache=True)
def _unit_update(x: Array, p: Array, aux: Array, idx: int, innov: float, r: float) -> None:
    """Scalar update with ``H = e_idx`` (a measured state component)."""
    col = A_WORK + W_COL
    s = p[idx, idx] + r
    for i in range(8):
        aux[col + i] = p[i, idx]
    for i in range(8):
        ki = aux[col + i] / s
        x[i] += ki * innov
        for j in range(8):
            p[i, j] -= ki * aux[col + j]


@numba.njit(cache=True)
def _row_update(x: Array, p: Array, aux: Array, innov: float, r: float) -> None:
    """Scalar update with the Jacobian row stored in the work area."""
    jac = A_WORK + W_JAC
    ph = A_WORK + W_PH
    s = r
    for i in range(8):
        acc = 0.0
        for j in range(8):
            acc += p[i, j] * aux[jac + j]
        aux[ph + i] = acc
        s += aux[jac + i] * acc
    for i in range(8):
        ki = aux[ph + i] / s
        x[i] += ki * innov
        for j in range(8):
            p[i, j] -= ki * aux[ph + j]


@numba.njit(cache=True)
def _lowpass3(aux: Array, o: int, v: V3, params: Array) -> V3:
    """First-order low-pass of a 3-vector; ``aux[o:o+3]`` last input, ``aux[o+3:o+6]`` output."""
    b0, b1, a1 = params[P_LP_B0], params[P_LP_B1], params[P_LP_A1]
    y = (
        b0 * v[0] + b1 * aux[o] - a1 * aux[o + 3],
        b0 * v[1] + b1 * aux[o + 1] - a1 * aux[o + 4],
        b0 * v[2] + b1 * aux[o + 2] - a1 * aux[o + 5],
    )
    _store3(aux, o, v)
    _store3(aux, o + 3, y)
    return y


@numba.njit(cache=True)
def _measure(
    f: V3, m: V3, q_pred: Q4, q_gb: Q4, aux: Array, params: Array, k: int, tilt_only: bool
) -> tuple[Q4, bool]:
    """TRIAD measurement ``q_GB_seg`` of segment ``k`` (0 upper, 1 lower) from segment-frame
    ``f`` and ``m``, gated against that sensor's field references. ``tilt_only`` replaces
    the field by the predicted one, so the measurement carries inclination only."""
    use_mag = params[P_USE_MAG] > 0.5 and not tilt_only
    ref_norm = aux[A_REF_NORM + k]
    if use_mag and ref_norm > 0.0:
        mn = v_norm(m)
        up = v_scale(f, 1.0 / v_norm(f))
        dip = math.asin(max(-1.0, min(1.0, -v_dot(m, up) / mn)))
        known = aux[A_HI_VALID + k] > 0.5
        norm_tol = params[P_NORM_TOL_HI] if known else params[P_MAG_NORM_TOL]
        dip_tol = params[P_DIP_TOL_HI] if known else params[P_MAG_DIP_TOL]
        if abs(mn / ref_norm - 1.0) > norm_tol or abs(dip - aux[A_REF_DIP + k]) > dip_tol:
            use_mag = False
    if not use_mag:
        # Field predicted from the current estimate: TRIAD then measures inclination only.
        m = q_rotate_inv(q_mul(q_gb, q_pred), (0.0, 1.0, -1.0))
    z = q_mul(q_conj(q_gb), triad(f, m))
    if q_dot(z, q_pred) < 0.0:
        z = (-z[0], -z[1], -z[2], -z[3])
    return z, use_mag


@numba.njit(cache=True)
def _hard_iron_accumulate(aux: Array, params: Array, dt: float, m: V3, k: int) -> None:
    """Add one field reading ``m`` (µT, sensor axes) of sensor ``k`` to its sphere fit.

    ``|m|² = 2 m·h + c`` is linear in the hard iron ``h`` and ``c``; the normal equations
    decay with time constant ``hard_iron_tau_s`` so the estimate follows slow changes.
    """
    lam = math.exp(-dt / params[P_HI_TAU])
    s0 = A_FIT_S + 16 * k
    g0 = A_FIT_G + 4 * k
    phi = (2.0 * m[0], 2.0 * m[1], 2.0 * m[2], 1.0)
    y = v_dot(m, m)
    for i in range(4):
        aux[g0 + i] = lam * aux[g0 + i] + phi[i] * y
        for j in range(4):
            aux[s0 + 4 * i + j] = lam * aux[s0 + 4 * i + j] + phi[i] * phi[j]


@numba.njit(cache=True)
def _hard_iron_solve(aux: Array, calib: Array, params: Array) -> None:
    """Solve both sphere fits where the field has been seen from enough directions (spread
    of ``m`` about its mean ≥ ``hard_iron_min_spread`` × |B| along every axis), then re-derive
    that sensor's magnetic references. Runs every 50 steps, so it may allocate."""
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
        radius2 = sol[3] + sol[0] ** 2 + sol[1] ** 2 + sol[2] ** 2
        if radius2 <= 0.0 or abs(math.sqrt(radius2) / ref - 1.0) > 0.5:
            continue
        _store3(aux, A_HARD_IRON + 3 * kk, (sol[0], sol[1], sol[2]))
        aux[A_HI_VALID + kk] = 1.0
        _rederive_references(aux, calib, kk)


@numba.njit(cache=True)
def _rederive_references(aux: Array, calib: Array, k: int) -> None:
    """GB as sensor ``k``'s magnetometer sees it, and the field's norm and dip, from the
    still-pose readings with the current hard iron removed (at the still pose the segment is
    aligned with GB by definition)."""
    s2s = _load4(calib, C_S2S_U + 4 * k)
    f = q_rotate(s2s, _load3(calib, C_STILL_F + 3 * k))
    m = q_rotate(s2s, v_sub(_load3(calib, C_STILL_M + 3 * k), _load3(aux, A_HARD_IRON + 3 * k)))
    _store4(aux, A_QGB + 4 * k, triad(f, m))
    mn = v_norm(m)
    up = v_scale(f, 1.0 / v_norm(f))
    aux[A_REF_NORM + k] = mn
    aux[A_REF_DIP + k] = math.asin(-v_dot(m, up) / mn)


@numba.njit(cache=True)
def rederive_magnetic_references(aux: Array, calib: Array) -> None:
    """After a change of calibration: each sensor's view of GB and its field references, from
    the new calibration (and the hard iron, where already known)."""
    aux[A_QGB : A_QGB + 4] = calib[C_QGB : C_QGB + 4]
    aux[A_QGB + 4 : A_QGB + 8] = calib[C_QGB_L : C_QGB_L + 4]
    for k in range(2):
        aux[A_REF_NORM + k] = calib[C_MAG_NORM + k]
        aux[A_REF_DIP + k] = calib[C_MAG_DIP + k]
        if aux[A_HI_VALID + k] > 0.5 and calib[C_HAS_STILL] > 0.5:
            _rederive_references(aux, calib, k)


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
    the elbow constraint. Inputs are raw sensor-frame readings (m/s², rad/s, µT), each (3,);
    ``aux`` must have ``N_AUX_TOTAL`` entries (state of the helpers and scratch space)."""
    first = aux[A_INIT] < 0.5
    if first:
        aux[A_QGB : A_QGB + 4] = calib[C_QGB : C_QGB + 4]
        aux[A_QGB + 4 : A_QGB + 8] = calib[C_QGB_L : C_QGB_L + 4]
        for k in range(2):
            aux[A_REF_NORM + k] = calib[C_MAG_NORM + k]
            aux[A_REF_DIP + k] = calib[C_MAG_DIP + k]
    raw_mu = (mag_u[0], mag_u[1], mag_u[2])
    raw_ml = (mag_l[0], mag_l[1], mag_l[2])
    if params[P_USE_HI] > 0.5 and calib[C_HAS_STILL] > 0.5 and dt > 0.0:
        for k in range(2):
            raw = raw_mu if k == 0 else raw_ml
            # Once the hard iron is known, a reading whose corrected norm is off is a
            # disturbance: keep it out of the fit so a magnet cannot drag the estimate.
            if aux[A_HI_VALID + k] > 0.5:
                mc = v_norm(v_sub(raw, _load3(aux, A_HARD_IRON + 3 * k)))
                if abs(mc / aux[A_REF_NORM + k] - 1.0) > params[P_NORM_TOL_HI]:
                    continue
            _hard_iron_accumulate(aux, params, dt, raw, k)
        aux[A_FIT_COUNT] += 1.0
        if aux[A_FIT_COUNT] >= 50.0:
            aux[A_FIT_COUNT] = 0.0
            _hard_iron_solve(aux, calib, params)
    qgb_u = _load4(aux, A_QGB)
    qgb_l = _load4(aux, A_QGB + 4)
    s2s_u = _load4(calib, C_S2S_U)
    s2s_l = _load4(calib, C_S2S_L)
    f_u = q_rotate(s2s_u, (acc_u[0], acc_u[1], acc_u[2]))
    w_u = q_rotate(s2s_u, v_sub((gyr_u[0], gyr_u[1], gyr_u[2]), _load3(calib, C_BIAS_U)))
    m_u = q_rotate(s2s_u, v_sub(raw_mu, _load3(aux, A_HARD_IRON)))
    f_l = q_rotate(s2s_l, (acc_l[0], acc_l[1], acc_l[2]))
    w_l = q_rotate(s2s_l, v_sub((gyr_l[0], gyr_l[1], gyr_l[2]), _load3(calib, C_BIAS_L)))
    m_l = q_rotate(s2s_l, v_sub(raw_ml, _load3(aux, A_HARD_IRON + 3)))
    if first:
        # Initial state from the first TRIAD solution (thesis App. B had 8 entries for 9
        # states), inclination only: recordings start in the calibration pose, whose heading
        # is GB's by definition and known far better (averaged) than from one noisy sample.
        ident = (1.0, 0.0, 0.0, 0.0)
        z, _ = _measure(f_u, m_u, ident, qgb_u, aux, params, 0, True)
        _store4(x, 0, z)
        z, _ = _measure(f_l, m_l, ident, qgb_l, aux, params, 1, True)
        _store4(x, 4, z)
        p[:, :] = 0.0
        for i in range(8):
            p[i, i] = params[P_P0]
        _store3(aux, A_PREV_W_U, w_u)
        _store3(aux, A_PREV_W_L, w_l)
        for i in range(3):
            aux[A_LP + i] = aux[A_LP + 3 + i] = f_u[i]
            aux[A_LP + 6 + i] = aux[A_LP + 9 + i] = f_l[i]
        aux[A_INIT] = 1.0
        return

    # ---- predict: q ← q ⊗ exp(½ω dt), P ← F P Fᵀ + Q
    d_u = q_exp(w_u, dt)
    d_l = q_exp(w_l, dt)
    _fill_right_mult(aux, A_WORK + W_FU, d_u)
    _fill_right_mult(aux, A_WORK + W_FL, d_l)
    q_u = q_mul(_load4(x, 0), d_u)
    q_l = q_mul(_load4(x, 4), d_l)
    _store4(x, 0, q_u)
    _store4(x, 4, q_l)
    sig_theta = params[P_GYRO_NOISE] ** 2 * dt + (params[P_BIAS_SIGMA] * dt) ** 2
    _predict_covariance(p, aux, x, sig_theta)

    # ---- remove the arm's own acceleration from the accelerometers (fixed shoulder pivot)
    if params[P_COMPENSATE] > 0.5 and dt > 0.0:
        dw_u = v_scale(v_sub(w_u, _load3(aux, A_PREV_W_U)), 1.0 / dt)
        dw_l = v_scale(v_sub(w_l, _load3(aux, A_PREV_W_L)), 1.0 / dt)
        r_u = _load3(calib, C_R_U)
        r_l = _load3(calib, C_R_L)
        e_u = _load3(calib, C_ELBOW)
        a_u = v_add(v_cross(dw_u, r_u), v_cross(w_u, v_cross(w_u, r_u)))
        a_e = v_add(v_cross(dw_u, e_u), v_cross(w_u, v_cross(w_u, e_u)))
        # Elbow acceleration from the upper-arm frame into the forearm frame.
        a_e_l = q_rotate_inv(q_l, q_rotate(q_u, a_e))
        a_l = v_add(a_e_l, v_add(v_cross(dw_l, r_l), v_cross(w_l, v_cross(w_l, r_l))))
        f_u = v_sub(f_u, a_u)
        f_l = v_sub(f_l, a_l)
    _store3(aux, A_PREV_W_U, w_u)
    _store3(aux, A_PREV_W_L, w_l)

    if params[P_USE_LP] > 0.5:
        f_u = _lowpass3(aux, A_LP, f_u, params)
        f_l = _lowpass3(aux, A_LP + 6, f_l, params)

    # ---- TRIAD measurements, noise inflated by residual acceleration and rotation rate
    for k in range(2):
        fk = f_u if k == 0 else f_l
        mk = m_u if k == 0 else m_l
        wk = w_u if k == 0 else w_l
        qg = qgb_u if k == 0 else qgb_l
        fn = v_norm(fk)
        if fn < 1.0 or v_norm(v_cross(fk, mk)) < 1e-6 * fn * v_norm(mk):
            continue  # free fall or field along gravity: no usable measurement
        dev = abs(fn - GRAVITY_M_S2) / params[P_ACC_TOL]
        rate = v_norm(wk) / params[P_GYR_TOL]
        inflate = 1.0 + dev * dev + rate * rate
        # Inclination from the accelerometer (fast), heading from the magnetometer (slow:
        # uncalibrated hard iron and disturbances make it the less reliable direction).
        z, _ = _measure(fk, mk, _load4(x, 4 * k), qg, aux, params, k, True)
        r = params[P_SIGMA_Q] ** 2 * inflate
        for i in range(4):
            _unit_update(x, p, aux, 4 * k + i, z[i] - x[4 * k + i], r)
        z, used = _measure(fk, mk, _load4(x, 4 * k), qg, aux, params, k, False)
        aux[A_MAG_U + k] = 1.0 if used else 0.0
        if used:
            r = params[P_SIGMA_H] ** 2 * inflate
            if params[P_USE_HI] > 0.5 and calib[C_HAS_STILL] > 0.5 and aux[A_HI_VALID + k] < 0.5:
                r *= 900.0  # hard iron not known yet: the field's direction is only roughly right
            for i in range(4):
                _unit_update(x, p, aux, 4 * k + i, z[i] - x[4 * k + i], r)

    # ---- elbow constraint Y_U · Z_L = 0 as a pseudo-measurement
    if params[P_USE_CONSTRAINT] > 0.5:
        h, gu, gl = constraint_gradients(_load4(x, 0), _load4(x, 4))
        for j in range(4):
            aux[A_WORK + W_JAC + j] = gu[j]
            aux[A_WORK + W_JAC + 4 + j] = gl[j]
        _row_update(x, p, aux, -h, params[P_SIGMA_C] ** 2)
        aux[A_CONSTRAINT] = h

    # ---- renormalise (the additive update leaves the unit sphere slightly)
    _store4(x, 0, q_normalize(_load4(x, 0)))
    _store4(x, 4, q_normalize(_load4(x, 4)))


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
            x, p, aux, dt, acc_u[i], gyr_u[i], mag_u[i], acc_l[i], gyr_l[i], mag_l[i],
            calib, params,
        )  # fmt: skip
        for j in range(8):
            out[i, j] = x[j]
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
