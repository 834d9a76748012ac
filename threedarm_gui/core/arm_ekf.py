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

The step runs in stages, each its own compiled function (:func:`ekf_step` lists them), on
flat vectors whose layouts are in :mod:`threedarm_gui.core.ekf_layout`. The same numba
kernel :func:`ekf_step` serves the streaming path (one call per sample) and
the batch path (:func:`ekf_run`, a compiled loop over it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.ekf_layout import (
    N_AUX,
    N_AUX_TOTAL,
    N_CALIB,
    N_PARAMS,
    N_STATE,
    STEP_COAST_L,
    STEP_COAST_U,
    STEP_GAP,
    STEP_NOT_INIT,
    STEP_REACQ_U,
    Aux,
    Calib,
    Param,
    State,
    Work,
)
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
from threedarm_gui.core.jit import jit, jit_inline

Array = NDArray[np.float64]

GRAVITY_M_S2 = 9.81


__all__ = [
    "N_AUX",
    "N_AUX_TOTAL",
    "N_CALIB",
    "N_PARAMS",
    "N_STATE",
    "ArmEkfParams",
    "calibration_vector",
    "ekf_run",
    "ekf_step",
    "first_hard_iron_solution",
    "rederive_magnetic_references",
]

#: Columns of the segment-orientation table ``ekf_run`` writes (N, 8): q_U then q_L.
OUT_Q_U = slice(0, 4)
OUT_Q_L = slice(4, 8)
N_OUT = 8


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
    #: A step longer than this (s) is a gap: both segments coast over it (no gyro), then
    #: one normal step with the sample after it.
    gap_s: float = 0.06
    #: Orientation random walk (rad/√s) while a segment coasts: a moving arm's rate is
    #: unknown, so after 1 s of coasting the orientation is ±1.5 rad uncertain.
    coast_noise_rad_sqrt_s: float = 1.5
    #: A missing gyro sample reuses the last rate for this long (s), then the rate is zero.
    hold_rate_s: float = 0.05
    #: After a coast the segment's heading is treated as lost until the magnetometer gives
    #: a fix (no elbow constraint meanwhile), for at most this (s).
    reacquire_s: float = 5.0
    #: Angle uncertainty (rad) of a segment restarted from a magnetometer fix.
    restart_sigma_rad: float = 0.1
    #: Size (µT) of the hard iron assumed while the sphere fit does not know it yet (an
    #: MPU-9250 board's own field is typically of this order, a fraction of the Earth's).
    #: The still-pose field references hold it exactly at the still pose; turned by θ away
    #: from there it tilts the field by up to 2·h·sin(θ/2)/|B_horizontal| (rad).
    hard_iron_prior_uT: float = 10.0
    #: The fix after a coast averages the accelerometer and the magnetometer over at least
    #: this long (s), in a frame fixed in GB (followed by the gyro): the arm's own
    #: acceleration averages out as its velocity change over the window, so a fast movement
    #: cannot fake the vertical as a single sample's reading does.
    reacquire_window_s: float = 0.3
    #: After the fix the segment counts as re-acquiring until its orientation variance is
    #: back within this factor of its value before the coast (4: the filter's own σ within
    #: 2×), for at most ``settle_max_s``: the restarted estimate still carries the fix's
    #: error and the other segment the error it gathered without the elbow constraint.
    settle_variance_ratio: float = 4.0
    settle_max_s: float = 5.0
    #: While a segment settles after a heading fix its inclination comes from the gravity
    #: direction alone (the heading keeps the fix's uncertainty); otherwise from TRIAD with
    #: the predicted field, which also keeps the heading's variance small.
    settle_tilt_from_gravity: bool = True
    #: A segment whose sensor is missing (after ``hold_rate_s``) turns with the other
    #: segment instead of standing still in GB: the forearm with the upper arm (the
    #: elbow's rates unknown, taken as zero), the upper arm with the part of the forearm's
    #: rate the elbow cannot make and of the rest the share the shoulder had over the
    #: recent movement (:func:`_shoulder_rate_from_forearm`);
    #: with both missing, both stand still. An arm moves mostly at the shoulder: standing
    #: still while the upper arm swung left a coasted forearm tens of cm off by the end of
    #: a 1-2 s outage.
    coast_with_other_segment: bool = True

    def vector(self, rate_hz: float) -> Array:
        """The flat parameter vector the kernel reads."""
        from threedarm_gui.core.preprocess import FirstOrderLowPass

        v = np.zeros(N_PARAMS)
        v[Param.GYRO_NOISE] = self.gyro_noise_rad_s_sqrt_hz
        v[Param.BIAS_SIGMA] = self.bias_sigma_rad_s
        v[Param.SIGMA_Q] = self.sigma_quat
        v[Param.SIGMA_C] = self.sigma_constraint
        v[Param.ACC_TOL] = self.acc_tolerance_m_s2
        v[Param.GYR_TOL] = self.gyr_tolerance_rad_s
        v[Param.MAG_NORM_TOL] = self.mag_norm_tolerance
        v[Param.MAG_DIP_TOL] = self.mag_dip_tolerance_rad
        v[Param.USE_CONSTRAINT] = float(self.use_constraint)
        v[Param.COMPENSATE] = float(self.compensate_acceleration)
        v[Param.USE_MAG] = float(self.use_magnetometer)
        if self.lowpass_hz is not None:
            lp = FirstOrderLowPass.design(self.lowpass_hz, rate_hz)
            v[Param.LP_B0], v[Param.LP_B1], v[Param.LP_A1], v[Param.USE_LP] = (
                lp.b0,
                lp.b1,
                lp.a1,
                1.0,
            )
        v[Param.P0] = self.p0
        v[Param.SIGMA_H] = self.sigma_heading
        v[Param.HI_TAU] = self.hard_iron_tau_s
        v[Param.HI_EXCITATION] = self.hard_iron_min_spread
        v[Param.USE_HI] = float(self.estimate_hard_iron)
        v[Param.NORM_TOL_HI] = self.mag_norm_tolerance_calibrated
        v[Param.DIP_TOL_HI] = self.mag_dip_tolerance_calibrated_rad
        v[Param.GAP_S] = self.gap_s
        v[Param.COAST_NOISE] = self.coast_noise_rad_sqrt_s
        v[Param.HOLD_S] = self.hold_rate_s
        v[Param.REACQUIRE_S] = self.reacquire_s
        v[Param.RESTART_SIGMA] = self.restart_sigma_rad
        v[Param.HI_PRIOR] = self.hard_iron_prior_uT
        v[Param.REACQ_WINDOW_S] = self.reacquire_window_s
        v[Param.SETTLE_RATIO] = self.settle_variance_ratio
        v[Param.SETTLE_MAX_S] = self.settle_max_s
        v[Param.SETTLE_GRAVITY] = float(self.settle_tilt_from_gravity)
        v[Param.COAST_FOLLOW] = float(self.coast_with_other_segment)
        return v


# ---------------------------------------------------------------- compiled kernel

# The work area starts after the auxiliary state in ``aux``.
_W = N_AUX

# The step's stages and helpers are compiled into it (numba inlines them at the IR level):
# as separate calls they cost about a quarter of the step's time.
_inline = jit_inline


@_inline
def _load3(a: Array, i: int) -> V3:
    return (a[i], a[i + 1], a[i + 2])


@_inline
def _load4(a: Array, i: int) -> Q4:
    return (a[i], a[i + 1], a[i + 2], a[i + 3])


@_inline
def _store4(a: Array, i: int, q: Q4) -> None:
    a[i], a[i + 1], a[i + 2], a[i + 3] = q[0], q[1], q[2], q[3]


@_inline
def _store3(a: Array, i: int, v: V3) -> None:
    a[i], a[i + 1], a[i + 2] = v[0], v[1], v[2]


# Per segment k (0 upper arm, 1 forearm): offset of its quaternion in the state, and of its
# 4×4 transition block in ``aux`` (plain int tuples: numba indexes them with a runtime k).
_SEG_OFFSETS = (int(State.Q_U), int(State.Q_L))
_F_OFFSETS = (_W + int(Work.F_U), _W + int(Work.F_L))


@_inline
def _seg(k: int) -> int:
    """Offset in the state of segment ``k``'s quaternion."""
    return _SEG_OFFSETS[k]


@_inline
def _f_block(k: int) -> int:
    """Offset in ``aux`` of segment ``k``'s 4×4 transition block."""
    return _F_OFFSETS[k]


@_inline
def _fill_right_mult(out: Array, o: int, d: Q4) -> None:
    """Row-major 4×4 ``F`` with ``q ⊗ d = F q`` into ``out[o : o + 16]``."""
    w, x, y, z = d
    out[o + 0], out[o + 1], out[o + 2], out[o + 3] = w, -x, -y, -z
    out[o + 4], out[o + 5], out[o + 6], out[o + 7] = x, w, z, -y
    out[o + 8], out[o + 9], out[o + 10], out[o + 11] = y, -z, w, x
    out[o + 12], out[o + 13], out[o + 14], out[o + 15] = z, y, -x, w


@jit
def triad_kernel(f: Array, m: Array) -> Array:
    """Compiled TRIAD on arrays (same as :func:`threedarm_gui.core.triad.triad_quaternion`)."""
    q = triad((f[0], f[1], f[2]), (m[0], m[1], m[2]))
    return np.array([q[0], q[1], q[2], q[3]])


@jit
def _xi(q: Array) -> Array:
    """Ξ(q) with ``q ⊗ (0, v) = Ξ(q) @ v``; note ``Ξ Ξᵀ = I − q qᵀ`` for unit q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    m = np.empty((4, 3))
    m[0, 0], m[0, 1], m[0, 2] = -x, -y, -z
    m[1, 0], m[1, 1], m[1, 2] = w, -z, y
    m[2, 0], m[2, 1], m[2, 2] = z, w, -x
    m[3, 0], m[3, 1], m[3, 2] = -y, x, w
    return m


@jit
def constraint_and_jacobian(x: Array) -> tuple[float, Array]:
    """``h = Y_U · Z_L`` and ``∂h/∂x`` (N_STATE,), for unit quaternions in ``x`` (test helper
    over the step's own :func:`~threedarm_gui.core.ekf_math.constraint_gradients`)."""
    h, gu, gl = constraint_gradients(_load4(x, _seg(0)), _load4(x, _seg(1)))
    jac = np.zeros(N_STATE)
    for j in range(4):
        jac[_seg(0) + j] = gu[j]
        jac[_seg(1) + j] = gl[j]
    return h, jac


@jit
def transition_matrix(w_u: Array, w_l: Array, dt: float) -> Array:
    """The exact N_STATE² state transition ``F`` for body rates ``w_u``, ``w_l`` (rad/s)."""
    buf = np.zeros(32)
    _fill_right_mult(buf, 0, q_exp((w_u[0], w_u[1], w_u[2]), dt))
    _fill_right_mult(buf, 16, q_exp((w_l[0], w_l[1], w_l[2]), dt))
    f = np.eye(N_STATE)
    for k in range(2):
        b = _seg(k)
        for i in range(4):
            for j in range(4):
                f[b + i, b + j] = buf[16 * k + 4 * i + j]
    return f


# ---- linear algebra on the state (in place, scratch in the work area)


@_inline
def _predict_covariance(p: Array, aux: Array, x: Array, sig_u: float, sig_l: float) -> None:
    """``P ← F P Fᵀ + Q`` in place. ``F`` is the identity except each segment's 4×4 block
    (in the work area); ``Q = ¼ σ_θ (I − q qᵀ)`` on each segment block (``Ξ Ξᵀ = I − q qᵀ``),
    with the angle variance ``σ_θ`` (rad²) of that segment."""
    n = N_STATE
    t0 = _W + Work.T
    for i in range(n):
        for j in range(n):
            aux[t0 + n * i + j] = p[i, j]
    for k in range(2):  # T = F P: only the segment rows change
        b, fo = _seg(k), _f_block(k)
        for r in range(4):
            for j in range(n):
                acc = 0.0
                for c in range(4):
                    acc += aux[fo + 4 * r + c] * p[b + c, j]
                aux[t0 + n * (b + r) + j] = acc
    for i in range(n):
        for j in range(n):
            p[i, j] = aux[t0 + n * i + j]
    for k in range(2):  # P = T Fᵀ: only the segment columns change
        b, fo = _seg(k), _f_block(k)
        for i in range(n):
            for r in range(4):
                acc = 0.0
                for c in range(4):
                    acc += aux[t0 + n * i + b + c] * aux[fo + 4 * r + c]
                p[i, b + r] = acc
    for k in range(2):
        b = _seg(k)
        sig_theta = sig_u if k == 0 else sig_l
        for r in range(4):
            for c in range(4):
                eye = 1.0 if r == c else 0.0
                p[b + r, b + c] += 0.25 * sig_theta * (eye - x[b + r] * x[b + c])


@_inline
def _unit_update(x: Array, p: Array, aux: Array, idx: int, innov: float, r: float) -> None:
    """Scalar update with ``H = e_idx`` (a measured state component)."""
    col = _W + Work.COL
    s = p[idx, idx] + r
    for i in range(N_STATE):
        aux[col + i] = p[i, idx]
    for i in range(N_STATE):
        ki = aux[col + i] / s
        x[i] += ki * innov
        for j in range(N_STATE):
            p[i, j] -= ki * aux[col + j]


@_inline
def _row_update(x: Array, p: Array, aux: Array, innov: float, r: float) -> None:
    """Scalar update with the Jacobian row stored in the work area."""
    jac = _W + Work.JAC
    ph = _W + Work.PH
    s = r
    for i in range(N_STATE):
        acc = 0.0
        for j in range(N_STATE):
            acc += p[i, j] * aux[jac + j]
        aux[ph + i] = acc
        s += aux[jac + i] * acc
    for i in range(N_STATE):
        ki = aux[ph + i] / s
        x[i] += ki * innov
        for j in range(N_STATE):
            p[i, j] -= ki * aux[ph + j]


# ---- magnetic references and the hard-iron fit


@_inline
def _reset_references(aux: Array, calib: Array) -> None:
    """Each sensor's view of GB and its field norm and dip, as the calibration gives them."""
    _store4(aux, Aux.QGB, _load4(calib, Calib.QGB))
    _store4(aux, Aux.QGB + 4, _load4(calib, Calib.QGB_L))
    for k in range(2):
        aux[Aux.REF_NORM + k] = calib[Calib.MAG_NORM + k]
        aux[Aux.REF_DIP + k] = calib[Calib.MAG_DIP + k]
        aux[Aux.GATE_NORM + k] = calib[Calib.GATE_NORM + k]
        aux[Aux.GATE_DIP + k] = calib[Calib.GATE_DIP + k]


@_inline
def _known_iron_gates(aux: Array, params: Array, k: int) -> tuple[float, float]:
    """Sensor ``k``'s field gates (norm fraction, dip rad) once its hard iron is known: the
    fixed ones, or tighter where the still pose measured a quieter sensor (not while the
    segment settles after a coast)."""
    norm_tol, dip_tol = params[Param.NORM_TOL_HI], params[Param.DIP_TOL_HI]
    if aux[Aux.SINCE_FIX + k] >= 0.0:
        # Settling after a restart from a coast: the heading is still degrees off, and a
        # field within the fixed gates corrects more than it disturbs.
        return norm_tol, dip_tol
    if aux[Aux.GATE_NORM + k] > 0.0:
        norm_tol = min(norm_tol, aux[Aux.GATE_NORM + k])
    if aux[Aux.GATE_DIP + k] > 0.0:
        dip_tol = min(dip_tol, aux[Aux.GATE_DIP + k])
    return norm_tol, dip_tol


@_inline
def _rederive_references(aux: Array, calib: Array, k: int) -> None:
    """GB as sensor ``k``'s magnetometer sees it, and the field's norm and dip, from the
    still-pose readings with the current hard iron removed (at the still pose the segment is
    aligned with GB by definition)."""
    s2s = _load4(calib, Calib.S2S_U if k == 0 else Calib.S2S_L)
    f = q_rotate(s2s, _load3(calib, Calib.STILL_F + 3 * k))
    m = q_rotate(
        s2s, v_sub(_load3(calib, Calib.STILL_M + 3 * k), _load3(aux, Aux.HARD_IRON + 3 * k))
    )
    _store4(aux, Aux.QGB + 4 * k, triad(f, m))
    mn = v_norm(m)
    up = v_scale(f, 1.0 / v_norm(f))
    aux[Aux.REF_NORM + k] = mn
    aux[Aux.REF_DIP + k] = math.asin(-v_dot(m, up) / mn)


@_inline
def _seed_hard_iron(aux: Array, calib: Array, params: Array) -> None:
    """Before the first step: each hard iron the calibration knows (a file's own first
    minutes, ``core.hard_iron_seed``) is removed from the field and the magnetic references
    re-derived with it, so a restart after an early outage finds a field that passes its
    gates. It is not taken as the fit's own: until the sphere fit, which keeps running, has
    a solution, the heading updates keep the unknown hard iron's noise and the fixed gates
    (near a magnetised object the seed is a sphere fitted to a field that is not one)."""
    if not (params[Param.USE_HI] > 0.5 and calib[Calib.HAS_STILL] > 0.5):
        return
    for k in range(2):
        if calib[Calib.HAS_HARD_IRON + k] > 0.5:
            _store3(aux, Aux.HARD_IRON + 3 * k, _load3(calib, Calib.HARD_IRON + 3 * k))
            _rederive_references(aux, calib, k)


@jit
def rederive_magnetic_references(aux: Array, calib: Array) -> None:
    """After a change of calibration: each sensor's view of GB and its field references, from
    the new calibration (and the hard iron, where already known)."""
    _reset_references(aux, calib)
    for k in range(2):
        known = aux[Aux.HI_VALID + k] > 0.5 or calib[Calib.HAS_HARD_IRON + k] > 0.5
        if known and calib[Calib.HAS_STILL] > 0.5:
            _rederive_references(aux, calib, k)


@_inline
def _hard_iron_accumulate(aux: Array, params: Array, dt: float, m: V3, k: int) -> None:
    """Add one field reading ``m`` (µT, sensor axes) of sensor ``k`` to its sphere fit.

    ``|m|² = 2 m·h + c`` is linear in the hard iron ``h`` and ``c``; the normal equations
    decay with time constant ``hard_iron_tau_s`` so the estimate follows slow changes.
    """
    lam = math.exp(-dt / params[Param.HI_TAU])
    s0 = Aux.FIT_S + 16 * k
    g0 = Aux.FIT_G + 4 * k
    phi = (2.0 * m[0], 2.0 * m[1], 2.0 * m[2], 1.0)
    y = v_dot(m, m)
    for i in range(4):
        aux[g0 + i] = lam * aux[g0 + i] + phi[i] * y
        for j in range(4):
            aux[s0 + 4 * i + j] = lam * aux[s0 + 4 * i + j] + phi[i] * phi[j]


@jit
def _hard_iron_solve(aux: Array, calib: Array, params: Array) -> None:
    """Solve both sphere fits where the field has been seen from enough directions (spread
    of ``m`` about its mean ≥ ``hard_iron_min_spread`` × |B| along every axis), then re-derive
    that sensor's magnetic references. Runs every 50 steps, so it may allocate."""
    for kk in range(2):
        s0 = Aux.FIT_S + 16 * kk
        g0 = Aux.FIT_G + 4 * kk
        s_ = aux[s0 : s0 + 16].reshape(4, 4).copy()
        g = aux[g0 : g0 + 4].copy()
        w = s_[3, 3]
        if w <= 0.0:
            continue
        mean = s_[:3, 3] / (2.0 * w)
        cov = s_[:3, :3] / (4.0 * w) - np.outer(mean, mean)
        ref = calib[Calib.MAG_NORM + kk]
        if ref <= 0.0 or np.linalg.eigvalsh(cov)[0] < (params[Param.HI_EXCITATION] * ref) ** 2:
            continue
        sol = np.linalg.solve(s_, g)
        radius2 = sol[3] + sol[0] ** 2 + sol[1] ** 2 + sol[2] ** 2
        if radius2 <= 0.0 or abs(math.sqrt(radius2) / ref - 1.0) > 0.5:
            continue
        _store3(aux, Aux.HARD_IRON + 3 * kk, (sol[0], sol[1], sol[2]))
        aux[Aux.HI_VALID + kk] = 1.0
        _rederive_references(aux, calib, kk)


@jit
def first_hard_iron_solution(
    t: Array, mag: Array, calib: Array, params: Array, k: int, solve_every: int
) -> Array:
    """The tracker's own sphere fit (:func:`_hard_iron_accumulate`, :func:`_hard_iron_solve`)
    over sensor ``k``'s valid field readings ``mag`` (n, 3) µT at times ``t`` (n,) s, solved
    every ``solve_every`` readings: its first solution (3,) µT in sensor axes, or NaN where it
    has none (``core.hard_iron_seed``)."""
    aux = np.zeros(N_AUX_TOTAL)
    count = 0
    for i in range(1, t.shape[0]):
        dt = t[i] - t[i - 1]
        if dt <= 0.0:
            continue
        _hard_iron_accumulate(aux, params, dt, (mag[i, 0], mag[i, 1], mag[i, 2]), k)
        count += 1
        if count % solve_every == 0:
            _hard_iron_solve(aux, calib, params)
            if aux[Aux.HI_VALID + k] > 0.5:
                o = Aux.HARD_IRON + 3 * k
                return aux[o : o + 3].copy()
    return np.full(3, np.nan)


@_inline
def _hard_iron_fit(
    aux: Array, calib: Array, params: Array, dt: float, mu: V3, ml: V3, ok_u: bool, ok_l: bool
) -> None:
    """Stage: feed both raw field readings (µT, sensor axes) to the sphere fits (where the
    sensor's sample is valid) and solve them every 50 steps."""
    if not (params[Param.USE_HI] > 0.5 and calib[Calib.HAS_STILL] > 0.5 and dt > 0.0):
        return
    for k in range(2):
        if not (ok_u if k == 0 else ok_l):
            continue
        raw = mu if k == 0 else ml
        # Once the hard iron is known, a reading whose corrected norm is off is a
        # disturbance: keep it out of the fit so a magnet cannot drag the estimate.
        if aux[Aux.HI_VALID + k] > 0.5:
            mc = v_norm(v_sub(raw, _load3(aux, Aux.HARD_IRON + 3 * k)))
            if abs(mc / aux[Aux.REF_NORM + k] - 1.0) > _known_iron_gates(aux, params, k)[0]:
                continue
        _hard_iron_accumulate(aux, params, dt, raw, k)
    aux[Aux.FIT_COUNT] += 1.0
    if aux[Aux.FIT_COUNT] >= 50.0:
        aux[Aux.FIT_COUNT] = 0.0
        _hard_iron_solve(aux, calib, params)


# ---- the stages of one step


@_inline
def _finite9(acc: Array, gyr: Array, mag: Array) -> bool:
    """All nine values of one sample are finite."""
    s = 0.0
    for i in range(3):
        s += acc[i] + gyr[i] + mag[i]
    return math.isfinite(s)


@_inline
def _segment_frame(
    acc: Array, gyr: Array, mag: V3, calib: Array, aux: Array, k: int
) -> tuple[V3, V3, V3]:
    """Stage: sensor ``k``'s raw readings in its segment frame: specific force with the
    accelerometer's correction (m/s²), rate without the gyro bias and with the gyro's scale
    correction (rad/s) and field without the hard iron (µT)."""
    s2s = _load4(calib, Calib.S2S_U if k == 0 else Calib.S2S_L)
    bias = _load3(calib, Calib.BIAS_U if k == 0 else Calib.BIAS_L)
    a = v_sub((acc[0], acc[1], acc[2]), _load3(calib, Calib.ACC_B + 3 * k))
    o = Calib.ACC_M + 9 * k  # the accelerometer's correction (identity unless found live)
    a = (
        calib[o] * a[0] + calib[o + 1] * a[1] + calib[o + 2] * a[2],
        calib[o + 3] * a[0] + calib[o + 4] * a[1] + calib[o + 5] * a[2],
        calib[o + 6] * a[0] + calib[o + 7] * a[1] + calib[o + 8] * a[2],
    )
    f = q_rotate(s2s, a)
    g = v_sub((gyr[0], gyr[1], gyr[2]), bias)
    o = Calib.GYRO_M + 9 * k  # the gyro's scale and cross-axis correction
    g = (
        calib[o] * g[0] + calib[o + 1] * g[1] + calib[o + 2] * g[2],
        calib[o + 3] * g[0] + calib[o + 4] * g[1] + calib[o + 5] * g[2],
        calib[o + 6] * g[0] + calib[o + 7] * g[1] + calib[o + 8] * g[2],
    )
    w = q_rotate(s2s, g)
    m = q_rotate(s2s, v_sub(mag, _load3(aux, Aux.HARD_IRON + 3 * k)))
    return f, w, m


@_inline
def _measure(
    f: V3, m: V3, q_pred: Q4, q_gb: Q4, aux: Array, params: Array, k: int, tilt_only: bool,
) -> tuple[Q4, bool]:  # fmt: skip
    """TRIAD measurement ``q_GB_seg`` of segment ``k`` (0 upper, 1 lower) from segment-frame
    ``f`` and ``m``, gated against that sensor's field references (the wider gates while
    its hard iron is unknown). ``tilt_only`` replaces the field by the predicted one, so the
    measurement carries inclination only."""
    use_mag = params[Param.USE_MAG] > 0.5 and not tilt_only
    ref_norm = aux[Aux.REF_NORM + k]
    if use_mag and ref_norm > 0.0:
        mn = v_norm(m)
        up = v_scale(f, 1.0 / v_norm(f))
        dip = math.asin(max(-1.0, min(1.0, -v_dot(m, up) / mn)))
        if aux[Aux.HI_VALID + k] > 0.5:
            norm_tol, dip_tol = _known_iron_gates(aux, params, k)
        else:
            norm_tol, dip_tol = params[Param.MAG_NORM_TOL], params[Param.MAG_DIP_TOL]
        if abs(mn / ref_norm - 1.0) > norm_tol or abs(dip - aux[Aux.REF_DIP + k]) > dip_tol:
            use_mag = False
    if not use_mag:
        # Field predicted from the current estimate: TRIAD then measures inclination only.
        m = q_rotate_inv(q_mul(q_gb, q_pred), (0.0, 1.0, -1.0))
    z = q_mul(q_conj(q_gb), triad(f, m))
    if q_dot(z, q_pred) < 0.0:
        z = (-z[0], -z[1], -z[2], -z[3])
    return z, use_mag


@_inline
def _initialise(
    x: Array, p: Array, aux: Array, params: Array,
    f_u: V3, w_u: V3, m_u: V3, f_l: V3, w_l: V3, m_l: V3,
) -> None:  # fmt: skip
    """Stage (first sample): the state from the first TRIAD solution, inclination only.

    Recordings start in the calibration pose, whose heading is GB's by definition and known
    far better (averaged) than from one noisy sample (thesis App. B had 8 entries for 9
    states)."""
    ident = (1.0, 0.0, 0.0, 0.0)
    for k in range(2):
        f, m = (f_u, m_u) if k == 0 else (f_l, m_l)
        z, _ = _measure(f, m, ident, _load4(aux, Aux.QGB + 4 * k), aux, params, k, True)
        _store4(x, _seg(k), z)
    p[:, :] = 0.0
    for i in range(N_STATE):
        p[i, i] = params[Param.P0]
    _store3(aux, Aux.PREV_W, w_u)
    _store3(aux, Aux.PREV_W + 3, w_l)
    for i in range(3):
        aux[Aux.LP + i] = aux[Aux.LP + 3 + i] = f_u[i]
        aux[Aux.LP + 6 + i] = aux[Aux.LP + 9 + i] = f_l[i]
    for k in range(2):
        aux[Aux.PREV_OK + k] = 1.0
        aux[Aux.SINCE_GYRO + k] = 0.0
        aux[Aux.SINCE_COAST + k] = math.inf
        aux[Aux.SINCE_FIX + k] = -1.0  # not settling
        aux[Aux.TILT_T + k] = -1.0
    aux[Aux.INIT] = 1.0


@_inline
def _interval_rate(aux: Array, params: Array, k: int, w: V3, ok: bool, dt: float) -> V3:
    """Segment ``k``'s rate (rad/s) over the step: the midpoint of the previous and this
    sample's rate (trapezoid, no half-sample lag), this one's after a gap; with this sample
    missing, the last rate for up to ``hold_rate_s``, then zero."""
    prev = _load3(aux, Aux.PREV_W + 3 * k)
    if ok:
        if aux[Aux.PREV_OK + k] > 0.5:
            return v_scale(v_add(prev, w), 0.5)
        return w
    if aux[Aux.SINCE_GYRO + k] + dt <= params[Param.HOLD_S]:
        return prev
    return (0.0, 0.0, 0.0)


#: Memory (s) of the recent rates that split the forearm's rate about the elbow's axes
#: between shoulder and elbow while the upper sensor is missing: several movements long.
RATE_STATS_TAU_S = 10.0


@_inline
def _track_rate_stats(aux: Array, q_u: Q4, q_l: Q4, r_u: V3, r_l: V3, dt: float) -> None:
    """With both sensors present: the mean products of both segments' rates (segment frames
    ``r_u``, ``r_l``) along the elbow's two axes, ``Y_U`` (flexion) and ``Z_L``
    (pronation), forgetting over ``RATE_STATS_TAU_S``."""
    a = 1.0 - math.exp(-dt / RATE_STATS_TAU_S)
    l_y = q_rotate_inv(q_u, q_rotate(q_l, r_l))[1]  # Ω_L · Y_U
    u_z = q_rotate_inv(q_l, q_rotate(q_u, r_u))[2]  # Ω_U · Z_L
    o = Aux.RATE_STATS
    aux[o] += a * (r_u[1] * l_y - aux[o])
    aux[o + 1] += a * (l_y * l_y - aux[o + 1])
    aux[o + 2] += a * (u_z * r_l[2] - aux[o + 2])
    aux[o + 3] += a * (r_l[2] * r_l[2] - aux[o + 3])


@_inline
def _shoulder_share(aux: Array, i: int) -> float:
    """The share of the forearm's rate along elbow axis ``i`` (0: ``Y_U``, 1: ``Z_L``) that
    was the upper arm's over the recent movement: the regression coefficient of the upper
    arm's component on the forearm's, in [0, 1]; one half without recent movement."""
    num, den = aux[Aux.RATE_STATS + 2 * i], aux[Aux.RATE_STATS + 2 * i + 1]
    if den <= 1e-6:
        return 0.5
    return min(1.0, max(0.0, num / den))


@_inline
def _shoulder_rate_from_forearm(aux: Array, q_u: Q4, q_l: Q4, r_l: V3) -> V3:
    """The upper arm's rate (rad/s, GB) estimated from the forearm's ``r_l`` (forearm frame)
    while the upper sensor is missing. In GB ``Ω_L = Ω_U + φ̇ Y_U + ψ̇ Z_L`` (flexion about the
    upper arm's y axis, pronation about the forearm's long axis): the part of ``Ω_L``
    across both elbow axes can only be the shoulder's; the parts along them are the
    shoulder's or the elbow's, split as they were over the recent movement
    (:func:`_shoulder_share`). All of it to the shoulder had turned the upper arm with the
    elbow's flexion (an elbow exercise: elevation errors up to 64° through an upper-sensor
    outage), and a fixed half split still by half as much."""
    w = q_rotate(q_l, r_l)
    y_u = q_rotate(q_u, (0.0, 1.0, 0.0))
    z_l = q_rotate(q_l, (0.0, 0.0, 1.0))
    a = (1.0 - _shoulder_share(aux, 0)) * v_dot(w, y_u)
    b = (1.0 - _shoulder_share(aux, 1)) * v_dot(w, z_l)
    return v_sub(w, v_add(v_scale(y_u, a), v_scale(z_l, b)))


@_inline
def _predict(
    x: Array, p: Array, aux: Array, params: Array,
    w_u: V3, w_l: V3, ok_u: bool, ok_l: bool, dt: float,
) -> None:  # fmt: skip
    """Stage: ``q ← q ⊗ exp(½ω dt)`` per segment, ``P ← F P Fᵀ + Q``; a segment whose
    sample is missing coasts (its angle variance grows with ``coast_noise``)."""
    r_u = _interval_rate(aux, params, 0, w_u, ok_u, dt)
    r_l = _interval_rate(aux, params, 1, w_l, ok_l, dt)
    if params[Param.COAST_FOLLOW] > 0.5:
        q_u, q_l = _load4(x, _seg(0)), _load4(x, _seg(1))
        if ok_u and ok_l:
            _track_rate_stats(aux, q_u, q_l, r_u, r_l, dt)
        elif ok_u and aux[Aux.SINCE_GYRO + 1] + dt > params[Param.HOLD_S]:
            r_l = q_rotate_inv(q_l, q_rotate(q_u, r_u))
        elif ok_l and aux[Aux.SINCE_GYRO] + dt > params[Param.HOLD_S]:
            r_u = q_rotate_inv(q_u, _shoulder_rate_from_forearm(aux, q_u, q_l, r_l))
    d_u = q_exp(r_u, dt)
    d_l = q_exp(r_l, dt)
    _fill_right_mult(aux, _f_block(0), d_u)
    _fill_right_mult(aux, _f_block(1), d_l)
    _store4(x, _seg(0), q_mul(_load4(x, _seg(0)), d_u))
    _store4(x, _seg(1), q_mul(_load4(x, _seg(1)), d_l))
    sig_theta = params[Param.GYRO_NOISE] ** 2 * dt + (params[Param.BIAS_SIGMA] * dt) ** 2
    coast = params[Param.COAST_NOISE] ** 2 * dt
    sig_u = sig_theta if ok_u else sig_theta + coast
    sig_l = sig_theta if ok_l else sig_theta + coast
    _predict_covariance(p, aux, x, sig_u, sig_l)
    for k in range(2):
        ok = ok_u if k == 0 else ok_l
        aux[Aux.SINCE_GYRO + k] = 0.0 if ok else aux[Aux.SINCE_GYRO + k] + dt


@_inline
def _coast_gap(x: Array, p: Array, aux: Array, params: Array, gap: float) -> None:
    """Stage (a step longer than ``gap_s``): both segments held over ``gap`` s with their
    uncertainty grown as for a missing sensor; the sample after the gap then gets one
    normal step. Nothing measured before the gap is carried over it (no midpoint, no ω̇)."""
    ident = (1.0, 0.0, 0.0, 0.0)
    _fill_right_mult(aux, _f_block(0), ident)
    _fill_right_mult(aux, _f_block(1), ident)
    coast = params[Param.COAST_NOISE] ** 2 * gap
    _predict_covariance(p, aux, x, coast, coast)
    for k in range(2):
        aux[Aux.PREV_OK + k] = 0.0
        aux[Aux.SINCE_GYRO + k] = math.inf
        aux[Aux.SINCE_COAST + k] = 0.0
        aux[Aux.HEADING_LOST + k] = 1.0
        aux[Aux.ACQ_T + k] = 0.0
        aux[Aux.LOST_VAR + k] = _heading_variance(x, p, k)


#: See :func:`_compensate_motion`: half of the 60° beyond which turning the elbow's
#: acceleration with the predicted heading leaves more than leaving it in.
LOST_COMPENSATE_RAD = math.radians(30.0)


@_inline
def _compensate_motion(
    x: Array, p: Array, aux: Array, calib: Array, params: Array,
    dt: float, w_u: V3, w_l: V3, f_u: V3, f_l: V3, ok_u: bool, ok_l: bool,
) -> tuple[V3, V3]:  # fmt: skip
    """Stage: remove the arm's own acceleration from both specific forces (fixed shoulder
    pivot, see module doc), using the predicted orientations; remembers ω for ω̇ and the
    midpoint rule. A segment's own rotation needs its this and previous rate; the elbow's
    acceleration in the forearm also needs the upper arm's and its heading, and the
    forearm's heading known or, while it is lost, still near (else it is left in)."""
    comp = params[Param.COMPENSATE] > 0.5 and dt > 0.0
    own_u = comp and ok_u and aux[Aux.PREV_OK] > 0.5
    own_l = comp and ok_l and aux[Aux.PREV_OK + 1] > 0.5
    # A heading off by δ turns the elbow's acceleration into the forearm frame off by δ:
    # removed, it leaves about |a|·δ, left in all of |a|. A lost forearm heading that the
    # coast left within LOST_COMPENSATE_RAD (1σ; a short outage, the forearm turned with the
    # upper arm) is still the better guess.
    sigma_l = 0.0
    if _heading_lost(aux, params, 1):
        sigma_l = 2.0 * math.sqrt(max(0.0, _heading_variance(x, p, 1)))
    elbow = own_u and not _heading_lost(aux, params, 0) and sigma_l <= LOST_COMPENSATE_RAD
    # The elbow's acceleration (upper-arm frame), known from the upper arm alone.
    a_e = (0.0, 0.0, 0.0)
    if own_u:
        dw_u = v_scale(v_sub(w_u, _load3(aux, Aux.PREV_W)), 1.0 / dt)
        r_u = _load3(calib, Calib.R_U)
        f_u = v_sub(f_u, v_add(v_cross(dw_u, r_u), v_cross(w_u, v_cross(w_u, r_u))))
        e_u = _load3(calib, Calib.ELBOW)
        a_e = v_add(v_cross(dw_u, e_u), v_cross(w_u, v_cross(w_u, e_u)))
    # What of the elbow's acceleration cannot be removed from the forearm's reading: its
    # size is known in any frame and goes into the inclination's noise.
    left = v_norm(a_e) * sigma_l if elbow else v_norm(a_e)
    if own_l:
        dw_l = v_scale(v_sub(w_l, _load3(aux, Aux.PREV_W + 3)), 1.0 / dt)
        r_l = _load3(calib, Calib.R_L)
        a_l = v_add(v_cross(dw_l, r_l), v_cross(w_l, v_cross(w_l, r_l)))
        if elbow:
            # Elbow acceleration from the upper-arm frame into the forearm frame.
            a_e_l = q_rotate_inv(_load4(x, _seg(1)), q_rotate(_load4(x, _seg(0)), a_e))
            a_l = v_add(a_e_l, a_l)
        f_l = v_sub(f_l, a_l)
    aux[Aux.ELBOW_ACC_LEFT] = left if comp else 0.0
    # The first sample after a coast has no previous rate, so no ω̇: a segment's own
    # acceleration stays in its reading, unknown (tens of degrees off the vertical when
    # the arm swings), and the coast's large variance would take it in whole.
    for k in range(2):
        ok = ok_u if k == 0 else ok_l
        own = own_u if k == 0 else own_l
        aux[Aux.UNCOMPENSATED + k] = 1.0 if comp and ok and not own else 0.0
    for k in range(2):
        ok = ok_u if k == 0 else ok_l
        if ok:
            _store3(aux, Aux.PREV_W + 3 * k, w_u if k == 0 else w_l)
        aux[Aux.PREV_OK + k] = 1.0 if ok else 0.0
    return f_u, f_l


@_inline
def _lowpass3(aux: Array, o: int, v: V3, params: Array) -> V3:
    """First-order low-pass of a 3-vector; ``aux[o:o+3]`` last input, ``aux[o+3:o+6]`` output."""
    b0, b1, a1 = params[Param.LP_B0], params[Param.LP_B1], params[Param.LP_A1]
    y = (
        b0 * v[0] + b1 * aux[o] - a1 * aux[o + 3],
        b0 * v[1] + b1 * aux[o + 1] - a1 * aux[o + 4],
        b0 * v[2] + b1 * aux[o + 2] - a1 * aux[o + 5],
    )
    _store3(aux, o, v)
    _store3(aux, o + 3, y)
    return y


@_inline
def _inclination_update(
    x: Array, p: Array, aux: Array, params: Array, k: int, f: V3, m: V3, inflate: float
) -> None:
    """Stage: TRIAD with the predicted field, so segment ``k`` learns its inclination from
    the accelerometer (fast) and nothing about its heading."""
    o = _seg(k)
    z, _ = _measure(f, m, _load4(x, o), _load4(aux, Aux.QGB + 4 * k), aux, params, k, True)
    r = params[Param.SIGMA_Q] ** 2 * inflate
    for i in range(4):
        _unit_update(x, p, aux, o + i, z[i] - x[o + i], r)


@_inline
def _heading_lost(aux: Array, params: Array, k: int) -> bool:
    """Segment ``k`` coasted and has had no magnetometer fix since (for up to reacquire_s)."""
    lost: bool = aux[Aux.HEADING_LOST + k] > 0.5
    return lost and aux[Aux.SINCE_COAST + k] < params[Param.REACQUIRE_S]


@_inline
def _gravity_update(
    x: Array, p: Array, aux: Array, params: Array, k: int, f: V3, inflate: float
) -> None:
    """Stage (re-acquiring): the measured up direction ``f/|f|`` (segment frame) against the
    predicted one, the third row of ``R(q_GB_seg)``, as three scalar updates: inclination
    only, the heading's uncertainty is left as it is."""
    o = _seg(k)
    up = v_scale(f, 1.0 / v_norm(f))
    r = (2.0 * params[Param.SIGMA_Q]) ** 2 * inflate  # unit-vector noise ≈ angle ≈ 2 × quat
    jac = _W + Work.JAC
    # One linearisation at the predicted state for all three rows (the joint update, done
    # row by row). Relinearising after each row, as a chain of independent scalar updates
    # would, moves the unobserved heading direction between rows, and with a coasted
    # heading's large variance that made gravity alone collapse it in a step or two: the
    # variance then claimed a heading the filter did not have.
    q0 = _load4(x, o)
    w, qx, qy, qz = q0
    for c in range(3):
        if c == 0:
            h, g = 2.0 * (qx * qz - w * qy), (-2.0 * qy, 2.0 * qz, -2.0 * w, 2.0 * qx)
        elif c == 1:
            h, g = 2.0 * (qy * qz + w * qx), (2.0 * qx, 2.0 * w, 2.0 * qz, 2.0 * qy)
        else:
            h = w * w - qx * qx - qy * qy + qz * qz
            g = (2.0 * w, -2.0 * qx, -2.0 * qy, 2.0 * qz)
        moved = 0.0  # g · (q − q0): the linearised effect of the rows already applied
        for j in range(4):
            moved += g[j] * (x[o + j] - q0[j])
        for i in range(N_STATE):
            aux[jac + i] = 0.0
        for j in range(4):
            aux[jac + o + j] = g[j]
        _row_update(x, p, aux, up[c] - h - moved, r)


@_inline
def _heading_direction(q: Q4) -> Q4:
    """The unit direction in quaternion space in which ``q_GB_seg`` moves when the segment
    turns about GB's vertical: ``(0, 0, 0, 1) ⊗ q`` normalised (a heading turn ε of a unit
    ``q`` is ``q + ε/2 · u``; between updates the state is slightly off the unit sphere)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (-q[3] / n, -q[2] / n, q[1] / n, q[0] / n)


@_inline
def _heading_variance(x: Array, p: Array, k: int) -> float:
    """Segment ``k``'s heading variance in quaternion units² (``uᵀ P u``, ``u`` from
    :func:`_heading_direction`)."""
    o = _seg(k)
    u = _heading_direction(_load4(x, o))
    v = 0.0
    for i in range(4):
        for j in range(4):
            v += u[i] * p[o + i, o + j] * u[j]
    return v


@_inline
def _hold_heading_variance(x: Array, p: Array, aux: Array, k: int) -> None:
    """Stage (re-acquiring): keep segment ``k``'s heading variance at least where the coast
    left it. Gravity says nothing about the heading, but the linearised updates of an
    orientation whose variance spans tens of degrees leak into it from step to step (one
    realistic session: the forearm's orientation variance from 1.5 to 2e-5 within a second,
    while it was 120° off), and the outage smoothing reads this variance to weigh the
    forward run against the backward one."""
    gap = aux[Aux.LOST_VAR + k] - _heading_variance(x, p, k)
    if gap <= 0.0:
        return
    o = _seg(k)
    u = _heading_direction(_load4(x, o))
    for i in range(4):
        for j in range(4):
            p[o + i, o + j] += gap * u[i] * u[j]


@_inline
def _unknown_hard_iron_variance(x: Array, aux: Array, params: Array, k: int) -> float:
    """Extra TRIAD variance (quaternion units²) of segment ``k``'s heading while its hard
    iron is unknown. The field references come from the still pose, hard iron included, so
    they are exact there (a segment at rest keeps its heading, e.g. the upper arm during an
    elbow exercise); turned by θ from the still pose the unknown hard iron ``h`` tilts the
    field by up to 2·h·sin(θ/2)/|B_h|. (A fixed ×900 made heading updates almost off until
    the fit was excited, and the heading drifted with the gyro meanwhile.)"""
    w = abs(x[_seg(k)])
    sin_half = math.sqrt(max(0.0, 1.0 - min(1.0, w * w)))  # sin(θ/2) from q_GB_seg
    b_h = aux[Aux.REF_NORM + k] * math.cos(aux[Aux.REF_DIP + k])
    if b_h <= 0.0:
        return 1.0
    angle = float(2.0 * params[Param.HI_PRIOR] * sin_half / b_h)  # rad
    return (0.5 * angle) ** 2  # a quaternion component moves by about half the angle


@_inline
def _heading_update(
    x: Array, p: Array, aux: Array, calib: Array, params: Array,
    k: int, f: V3, m: V3, inflate: float,
) -> None:  # fmt: skip
    """Stage: TRIAD with the measured field where it passes the gates (slow: uncalibrated
    hard iron and disturbances make heading the less reliable direction)."""
    o = _seg(k)
    qg = _load4(aux, Aux.QGB + 4 * k)
    z, used = _measure(f, m, _load4(x, o), qg, aux, params, k, False)
    aux[Aux.MAG_USED + k] = 1.0 if used else 0.0
    if not used:
        return
    r = params[Param.SIGMA_H] ** 2 * inflate
    if params[Param.USE_HI] > 0.5 and calib[Calib.HAS_STILL] > 0.5 and aux[Aux.HI_VALID + k] < 0.5:
        r += _unknown_hard_iron_variance(x, aux, params, k) * inflate
    for i in range(4):
        _unit_update(x, p, aux, o + i, z[i] - x[o + i], r)


@_inline
def _triad_updates(
    x: Array, p: Array, aux: Array, calib: Array, params: Array,
    f_u: V3, w_u: V3, m_u: V3, f_l: V3, w_l: V3, m_l: V3, ok_u: bool, ok_l: bool,
) -> None:  # fmt: skip
    """Stage: inclination then heading update of each segment whose sample is valid, with a
    TRIAD noise inflated by the residual acceleration and the rotation rate."""
    for k in range(2):
        if not (ok_u if k == 0 else ok_l):
            aux[Aux.MAG_USED + k] = 0.0
            continue
        f, w, m = (f_u, w_u, m_u) if k == 0 else (f_l, w_l, m_l)
        if aux[Aux.UNCOMPENSATED + k] > 0.5:
            aux[Aux.MAG_USED + k] = 0.0
            continue  # see _compensate_motion
        fn = v_norm(f)
        if fn < 1.0 or v_norm(v_cross(f, m)) < 1e-6 * fn * v_norm(m):
            continue  # free fall or field along gravity: no usable measurement
        dev = abs(fn - GRAVITY_M_S2) / params[Param.ACC_TOL]
        rate = v_norm(w) / params[Param.GYR_TOL]
        inflate = 1.0 + dev * dev + rate * rate
        if k == 1:
            # The acceleration left in the forearm's reading tilts the measured vertical by
            # up to |a|/g rad, whatever it does to the norm (after a 0.12 s outage of a
            # swinging arm: 5.3 m/s², 32°, and with the coast's large variance the forearm
            # went 30° off within 0.1 s); as a variance of the unit vector, in units of the
            # update's own (2 σ_q)².
            tilt = aux[Aux.ELBOW_ACC_LEFT] / GRAVITY_M_S2
            inflate += tilt * tilt / (2.0 * params[Param.SIGMA_Q]) ** 2
        if _heading_lost(aux, params, k):
            # Re-acquiring after coasting: the heading is as uncertain as the inclination.
            # The tilt-only TRIAD quaternion (small noise on all four components) would pin
            # the coasted heading, so the inclination comes from the gravity direction
            # alone; the heading waits for the averaged fix (:func:`_reacquire`).
            aux[Aux.MAG_USED + k] = 0.0
            _gravity_update(x, p, aux, params, k, f, inflate)
            _hold_heading_variance(x, p, aux, k)
        else:
            if params[Param.SETTLE_GRAVITY] > 0.5 and aux[Aux.TILT_T + k] >= 0.0:
                # Settling after a fix: TRIAD's full quaternion with the predicted field
                # has the predicted heading, and its small noise on all four components
                # would shrink the restarted heading's variance at once, pinning a fix
                # degrees off (one realistic session: the forearm 10° off for 40 s) where
                # the elbow constraint and the field should pull it back.
                _gravity_update(x, p, aux, params, k, f, inflate)
            else:
                _inclination_update(x, p, aux, params, k, f, m, inflate)
            _heading_update(x, p, aux, calib, params, k, f, m, inflate)


@_inline
def _sensor_velocity(calib: Array, k: int, w: V3) -> V3:
    """Sensor ``k``'s velocity (m/s, segment frame) from its segment's rotation ``w`` about
    the shoulder (upper arm) or the elbow (forearm: the elbow's own velocity is left out)."""
    return v_cross(w, _load3(calib, Calib.R_U if k == 0 else Calib.R_L))


@_inline
def _elbow_velocity_gb(
    x: Array, aux: Array, calib: Array, params: Array, w_u: V3, ok_u: bool
) -> V3:
    """The elbow's velocity (m/s, GB) from the upper arm's rotation ``w_u`` about the
    shoulder; NaN where the upper arm's sample or heading is missing."""
    if not ok_u or _heading_lost(aux, params, 0):
        return (math.nan, math.nan, math.nan)
    return q_rotate(_load4(x, _seg(0)), v_cross(w_u, _load3(calib, Calib.ELBOW)))


#: The heading fix after a coast: repetitions of the elbow's velocity-change correction
#: (each turns it into the window's frame with the previous fix), and how far (fraction)
#: the corrected average may be from gravity's norm (an MPU-9250's accelerometer bias and
#: scale errors stay within about 0.9 m/s², below 10 %).
REACQ_ELBOW_ITERATIONS = 3
REACQ_GRAVITY_TOL = 0.1
#: ... and how far (the sine of the angle) the forearm's fix may be from across the upper
#: arm's flexion axis. The tracker's own estimates, with the strap errors the aligned
#: refinement leaves, the soft tissue and the upper arm's own error, were up to 21° from it
#: on realistic sessions with every effect (diagnostic seeds, p99 up to 9°); 15° had refused
#: good fixes for seconds.
REACQ_HINGE_TOL = math.sin(math.radians(30.0))


@_inline
def _reacquire(
    x: Array, p: Array, aux: Array, calib: Array, params: Array,
    k: int, dt: float, f: V3, w: V3, m: V3, ok: bool, d: Q4, v_elbow: V3,
) -> None:  # fmt: skip
    """Stage (segment ``k``'s heading lost after a coast): average the raw specific force
    ``f`` and the field ``m`` in the frame of the first sample after the coast, which is
    fixed in GB (``d``: this step's predicted rotation, which carries the current segment
    frame into it). There ``∫ f dt = g T + Δv``: gravity, plus the sensor's velocity change,
    of which the part from the segment's rotation is known and removed, and for the forearm
    the elbow's (``v_elbow``, GB, known while the upper arm is: turned into the window's
    frame with a first fix, then the fix repeated). Once the window is
    ``reacquire_window_s`` long and the averaged field passes the field gates (norm and dip
    against the still pose), the segment restarts from TRIAD of the two averages, carried
    to now by the gyro, ``restart_sigma`` uncertain."""
    if not _heading_lost(aux, params, k):
        aux[Aux.ACQ_T + k] = 0.0
        return
    dq = Aux.ACQ_DQ + 4 * k
    if aux[Aux.ACQ_T + k] <= 0.0:
        if not ok:
            return
        _store4(aux, dq, (1.0, 0.0, 0.0, 0.0))
        _store3(aux, Aux.ACQ_F + 3 * k, (0.0, 0.0, 0.0))
        _store3(aux, Aux.ACQ_M + 3 * k, (0.0, 0.0, 0.0))
        _store3(aux, Aux.ACQ_V0 + 3 * k, _sensor_velocity(calib, k, w))
        if k == 1:
            _store3(aux, Aux.ACQ_VE0, v_elbow)
    else:
        _store4(aux, dq, q_normalize(q_mul(_load4(aux, dq), d)))
    if not ok:
        return
    rot = _load4(aux, dq)
    h = max(dt, 1e-9)
    acc_f = v_add(_load3(aux, Aux.ACQ_F + 3 * k), v_scale(q_rotate(rot, f), h))
    acc_m = v_add(_load3(aux, Aux.ACQ_M + 3 * k), v_scale(q_rotate(rot, m), h))
    _store3(aux, Aux.ACQ_F + 3 * k, acc_f)
    _store3(aux, Aux.ACQ_M + 3 * k, acc_m)
    span = aux[Aux.ACQ_T + k] + h
    aux[Aux.ACQ_T + k] = span
    if span < params[Param.REACQ_WINDOW_S]:
        return
    dv = v_sub(q_rotate(rot, _sensor_velocity(calib, k, w)), _load3(aux, Aux.ACQ_V0 + 3 * k))
    g_avg = v_scale(v_sub(acc_f, dv), 1.0 / span)
    m_avg = v_scale(acc_m, 1.0 / span)
    ref_norm = aux[Aux.REF_NORM + k]
    gn, mn = v_norm(g_avg), v_norm(m_avg)
    if gn < 1.0:
        return
    o = _seg(k)
    qg = _load4(aux, Aux.QGB + 4 * k)
    use_mag = params[Param.USE_MAG] > 0.5 and ref_norm > 0.0 and mn > 0.0
    dve = v_sub(v_elbow, _load3(aux, Aux.ACQ_VE0))
    elbow_known = k == 1 and math.isfinite(dve[0] + dve[1] + dve[2])
    g_fix = g_avg
    if use_mag:
        # The gates are checked on gravity without the elbow's velocity change, turned into
        # the window's frame by the fix it gives with the field (a fixed point, found by
        # repeating the fix): with the arm swinging, the elbow's acceleration left in
        # tilted the averaged gravity by up to 18° over a 0.3 s window (one realistic
        # session), so an undisturbed field failed the dip gate for 2 s after an outage.
        # A tilt about the field keeps the dip, so what is left must also have gravity's
        # norm: a window the correction cannot explain is no fix.
        if elbow_known:
            for _ in range(REACQ_ELBOW_ITERATIONS):
                q_m = q_mul(q_conj(qg), triad(g_fix, m_avg))
                g_fix = v_sub(g_avg, v_scale(q_rotate_inv(q_m, dve), 1.0 / span))
        gn = v_norm(g_fix)
        dip = math.asin(max(-1.0, min(1.0, -v_dot(m_avg, g_fix) / (gn * mn))))
        use_mag = (
            abs(mn / ref_norm - 1.0) <= params[Param.MAG_NORM_TOL]
            and abs(dip - aux[Aux.REF_DIP + k]) <= params[Param.MAG_DIP_TOL]
            and abs(gn / GRAVITY_M_S2 - 1.0) <= REACQ_GRAVITY_TOL
        )
    q0 = (1.0, 0.0, 0.0, 0.0)  # the segment at the window's start
    if use_mag:
        q0 = q_mul(q_conj(qg), triad(g_fix, m_avg))
        if elbow_known:
            # The correction's fixed point need not be unique: with the elbow 4 m/s² off
            # over the window (a realistic session), repeating it from the raw average
            # settled 52° from the vertical with gravity's norm and the still pose's dip.
            # The forearm hangs on the elbow's hinge: its long axis must be across the upper
            # arm's flexion axis, as the elbow constraint has it.
            y_u = q_rotate(_load4(x, _seg(0)), (0.0, 1.0, 0.0))
            z_l = q_rotate(q_mul(q0, rot), (0.0, 0.0, 1.0))
            use_mag = abs(v_dot(y_u, z_l)) <= REACQ_HINGE_TOL
    if not use_mag:
        # A disturbed field (or an unknown hard iron far from the still pose): the
        # inclination alone, the predicted heading kept; the heading stays lost and a new
        # window starts.
        q_pred0 = q_mul(_load4(x, o), q_conj(rot))
        m_avg = q_rotate_inv(q_mul(qg, q_pred0), (0.0, 1.0, -1.0))
        q0 = q_mul(q_conj(qg), triad(g_avg, m_avg))
        if elbow_known:
            g_avg = v_sub(g_avg, v_scale(q_rotate_inv(q0, dve), 1.0 / span))
            q0 = q_mul(q_conj(qg), triad(g_avg, m_avg))
    z = q_normalize(q_mul(q0, rot))
    if q_dot(z, _load4(x, o)) < 0.0:
        z = (-z[0], -z[1], -z[2], -z[3])
    _store4(x, o, z)
    aux[Aux.ACQ_T + k] = 0.0
    if not use_mag:
        return
    v = 0.25 * params[Param.RESTART_SIGMA] ** 2
    for i in range(N_STATE):
        for j in range(4):
            p[o + j, i] = 0.0
            p[i, o + j] = 0.0
    for i in range(4):
        for j in range(4):
            p[o + i, o + j] = v * ((1.0 if i == j else 0.0) - z[i] * z[j])
    aux[Aux.HEADING_LOST + k] = 0.0
    aux[Aux.SINCE_FIX + k] = 0.0
    aux[Aux.FIX_VAR + k] = 3.0 * v  # the trace of the block just set
    aux[Aux.TILT_T + k] = 0.0


@_inline
def _settling(p: Array, aux: Array, params: Array, k: int, dt: float) -> bool:
    """Whether segment ``k`` (with a sample this step) is still settling after a heading
    fix (:class:`ArmEkfParams` ``settle_variance_ratio``); while it is not, its orientation
    variance is remembered as the level to come back to after the next coast."""
    o = _seg(k)
    var = p[o, o] + p[o + 1, o + 1] + p[o + 2, o + 2] + p[o + 3, o + 3]
    if aux[Aux.TILT_T + k] >= 0.0:
        tilt_t = aux[Aux.TILT_T + k] + dt
        aux[Aux.TILT_T + k] = tilt_t if tilt_t < params[Param.SETTLE_MAX_S] else -1.0
    since = aux[Aux.SINCE_FIX + k]
    if since >= 0.0:
        since += dt
        ratio = params[Param.SETTLE_RATIO]
        # With the inclination from gravity alone while settling, the heading keeps an honest
        # variance, above the level the TRIAD inclination updates held it at before the
        # coast: settled also once the fix's own uncertainty has come down by the ratio.
        fix_down = params[Param.SETTLE_GRAVITY] > 0.5 and var <= aux[Aux.FIX_VAR + k] / ratio
        if (
            since < params[Param.SETTLE_MAX_S]
            and not fix_down
            and var > (ratio * aux[Aux.SETTLE_REF + k])
        ):
            aux[Aux.SINCE_FIX + k] = since
            return True
        aux[Aux.SINCE_FIX + k] = -1.0
    aux[Aux.SETTLE_REF + k] = var
    return False


@_inline
def _constraint_update(x: Array, p: Array, aux: Array, params: Array) -> None:
    """Stage: the elbow constraint ``Y_U · Z_L = 0`` as a scalar pseudo-measurement (not
    while a heading is lost: a wrong heading cannot meet it, and it would pin the wrong one)."""
    if params[Param.USE_CONSTRAINT] < 0.5:
        return
    if _heading_lost(aux, params, 0) or _heading_lost(aux, params, 1):
        return
    h, gu, gl = constraint_gradients(_load4(x, _seg(0)), _load4(x, _seg(1)))
    jac = _W + Work.JAC
    for i in range(N_STATE):
        aux[jac + i] = 0.0
    for j in range(4):
        aux[jac + _seg(0) + j] = gu[j]
        aux[jac + _seg(1) + j] = gl[j]
    _row_update(x, p, aux, -h, params[Param.SIGMA_C] ** 2)
    aux[Aux.CONSTRAINT] = h


@jit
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
    """One EKF cycle in place over ``dt`` (s). Inputs are raw sensor-frame readings (m/s²,
    rad/s, µT), each (3,); ``x`` (N_STATE,), ``p`` (N_STATE, N_STATE); ``aux`` must have
    ``N_AUX_TOTAL`` entries (state of the helpers and scratch space).

    Stages: hard-iron fit → segment-frame inputs → (first sample: initialise) → predict →
    motion compensation → optional low-pass → inclination and heading updates → elbow
    constraint update → renormalise."""
    first = aux[Aux.INIT] < 0.5
    if first:
        _reset_references(aux, calib)
        _seed_hard_iron(aux, calib, params)
    # A sensor's sample is used only when all nine values are finite (the caller turns bad
    # and missing samples into NaN).
    ok_u = _finite9(acc_u, gyr_u, mag_u)
    ok_l = _finite9(acc_l, gyr_l, mag_l)
    raw_mu = (mag_u[0], mag_u[1], mag_u[2])
    raw_ml = (mag_l[0], mag_l[1], mag_l[2])
    _hard_iron_fit(aux, calib, params, dt, raw_mu, raw_ml, ok_u, ok_l)
    f_u, w_u, m_u = _segment_frame(acc_u, gyr_u, raw_mu, calib, aux, 0)
    f_l, w_l, m_l = _segment_frame(acc_l, gyr_l, raw_ml, calib, aux, 1)
    if first:
        if ok_u and ok_l:
            _initialise(x, p, aux, params, f_u, w_u, m_u, f_l, w_l, m_l)
            aux[Aux.FLAGS] = 0.0
        else:
            aux[Aux.FLAGS] = float(STEP_NOT_INIT | STEP_COAST_U | STEP_COAST_L)
        return
    flags = 0
    if dt > params[Param.GAP_S] and aux[Aux.DT_NOMINAL] > 0.0:
        _coast_gap(x, p, aux, params, dt - aux[Aux.DT_NOMINAL])
        dt = aux[Aux.DT_NOMINAL]
        flags |= STEP_GAP
    elif dt > 0.0:
        aux[Aux.DT_NOMINAL] = dt
    q_u0, q_l0 = _load4(x, _seg(0)), _load4(x, _seg(1))
    _predict(x, p, aux, params, w_u, w_l, ok_u, ok_l, dt)
    # This step's rotation of each segment (for the re-acquisition's fixed frame).
    d_u = q_mul(q_conj(q_u0), _load4(x, _seg(0)))
    d_l = q_mul(q_conj(q_l0), _load4(x, _seg(1)))
    raw_fu, raw_fl = f_u, f_l
    f_u, f_l = _compensate_motion(x, p, aux, calib, params, dt, w_u, w_l, f_u, f_l, ok_u, ok_l)
    if params[Param.USE_LP] > 0.5:
        if ok_u:
            f_u = _lowpass3(aux, Aux.LP, f_u, params)
        if ok_l:
            f_l = _lowpass3(aux, Aux.LP + 6, f_l, params)
    _triad_updates(x, p, aux, calib, params, f_u, w_u, m_u, f_l, w_l, m_l, ok_u, ok_l)
    v_elbow = _elbow_velocity_gb(x, aux, calib, params, w_u, ok_u)
    _reacquire(x, p, aux, calib, params, 0, dt, raw_fu, w_u, m_u, ok_u, d_u, v_elbow)
    _reacquire(x, p, aux, calib, params, 1, dt, raw_fl, w_l, m_l, ok_l, d_l, v_elbow)
    _constraint_update(x, p, aux, params)
    # The additive updates leave the unit sphere slightly.
    for k in range(2):
        _store4(x, _seg(k), q_normalize(_load4(x, _seg(k))))
        # Coasting and re-acquiring, per segment (STEP_*_L is STEP_*_U shifted by one).
        if not (ok_u if k == 0 else ok_l):
            aux[Aux.SINCE_COAST + k] = 0.0
            aux[Aux.COAST_LEN + k] += dt
            if aux[Aux.COAST_LEN + k] > params[Param.HOLD_S]:
                aux[Aux.HEADING_LOST + k] = 1.0
                aux[Aux.ACQ_T + k] = 0.0  # the window restarts after the coast
            aux[Aux.LOST_VAR + k] = _heading_variance(x, p, k)
            flags |= STEP_COAST_U << k
        else:
            aux[Aux.SINCE_COAST + k] += dt
            aux[Aux.COAST_LEN + k] = 0.0
            if _heading_lost(aux, params, k) or _settling(p, aux, params, k, dt):
                flags |= STEP_REACQ_U << k
    aux[Aux.FLAGS] = float(flags)


@jit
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
    flags: Array,
    var: NDArray[np.float32],
    var_flags: int,
) -> None:
    """Batch: :func:`ekf_step` for every row; writes the segment orientations (N, N_OUT),
    q_U then q_L, into ``out``, each step's ``STEP_*`` flags (N,) into ``flags`` and, when
    ``var`` has N rows (pass (0, 2) for none), each segment's orientation variance (the
    trace of its 4×4 block of P; (N, 2), U then L) into ``var``: on every row for
    ``var_flags`` −1, else on the rows with one of the ``STEP_*`` bits ``var_flags`` (the
    other rows are left as they are, so an ``np.empty`` table for the outage smoothing's
    coasting and re-acquiring rows costs no memory on a session without outages)."""
    with_var = var.shape[0] == t.shape[0]
    for i in range(t.shape[0]):
        dt = t[i] - t_prev if t_prev == t_prev else 0.0
        ekf_step(
            x, p, aux, dt, acc_u[i], gyr_u[i], mag_u[i], acc_l[i], gyr_l[i], mag_l[i],
            calib, params,
        )  # fmt: skip
        for j in range(4):
            out[i, j] = x[_seg(0) + j]
            out[i, 4 + j] = x[_seg(1) + j]
        flags[i] = aux[Aux.FLAGS]
        if with_var and (var_flags < 0 or int(aux[Aux.FLAGS]) & var_flags):
            for k in range(2):
                o = _seg(k)
                var[i, k] = p[o, o] + p[o + 1, o + 1] + p[o + 2, o + 2] + p[o + 3, o + 3]
        t_prev = t[i]


#: Once a sensor's hard iron is known its field is gated at this many standard deviations of
#: the norm and dip it showed in the still pose (its own noise), never wider than the fixed
#: ``mag_*_tolerance_calibrated`` gates: a quiet sensor then rejects the few-percent changes
#: a magnetised object near the workspace makes, which the fixed gates, sized for noisy
#: sensors, let through. The floors cover what the still pose cannot show: the hard-iron
#: fit's own error and the field's slow drift over a session.
GATE_SIGMAS = 3.0
MIN_GATE_NORM = 0.01
MIN_GATE_DIP_RAD = math.radians(0.5)


def calibration_vector(calib: object) -> Array:
    """Flatten a :class:`~threedarm_gui.core.body_calibration.BodyCalibration` for the kernel
    (layout :class:`~threedarm_gui.core.ekf_layout.Calib`)."""
    from threedarm_gui.core import quaternion as qt
    from threedarm_gui.core.body_calibration import BodyCalibration

    assert isinstance(calib, BodyCalibration)
    v = np.zeros(N_CALIB)
    v[Calib.QGB : Calib.QGB + 4] = calib.q_enu_gb
    v[Calib.QGB_L : Calib.QGB_L + 4] = qt.multiply(
        qt.from_axis_angle([0.0, 0.0, 1.0], calib.lower_heading_offset_rad), calib.q_enu_gb
    )
    v[Calib.S2S_U : Calib.S2S_U + 4] = calib.upper_sensor_to_segment
    v[Calib.S2S_L : Calib.S2S_L + 4] = calib.lower_sensor_to_segment
    v[Calib.BIAS_U : Calib.BIAS_U + 3] = calib.gyro_bias_upper_rad_s
    v[Calib.BIAS_L : Calib.BIAS_L + 3] = calib.gyro_bias_lower_rad_s
    v[Calib.GYRO_M : Calib.GYRO_M + 9] = calib.gyro_matrix("upper").reshape(9)
    v[Calib.GYRO_M + 9 : Calib.GYRO_M + 18] = calib.gyro_matrix("lower").reshape(9)
    v[Calib.ACC_M : Calib.ACC_M + 9] = calib.accel_matrix("upper").reshape(9)
    v[Calib.ACC_M + 9 : Calib.ACC_M + 18] = calib.accel_matrix("lower").reshape(9)
    v[Calib.ACC_B : Calib.ACC_B + 3] = calib.accel_bias("upper")
    v[Calib.ACC_B + 3 : Calib.ACC_B + 6] = calib.accel_bias("lower")
    for k, sensor in enumerate(("upper", "lower")):
        h = calib.hard_iron(sensor)
        if h is not None:
            v[Calib.HARD_IRON + 3 * k : Calib.HARD_IRON + 3 * k + 3] = h
            v[Calib.HAS_HARD_IRON + k] = 1.0
    v[Calib.R_U : Calib.R_U + 3] = calib.upper_offset
    v[Calib.R_L : Calib.R_L + 3] = calib.lower_offset
    v[Calib.ELBOW : Calib.ELBOW + 3] = (0.0, 0.0, -calib.upper_length_m)
    still = (calib.still_force_upper_m_s2, calib.still_field_upper_uT,
             calib.still_force_lower_m_s2, calib.still_field_lower_uT)  # fmt: skip
    if all(a is not None for a in still):
        v[Calib.STILL_F : Calib.STILL_F + 3] = still[0]
        v[Calib.STILL_M : Calib.STILL_M + 3] = still[1]
        v[Calib.STILL_F + 3 : Calib.STILL_F + 6] = still[2]
        v[Calib.STILL_M + 3 : Calib.STILL_M + 6] = still[3]
        v[Calib.HAS_STILL] = 1.0
    for k, sensor in enumerate(("upper", "lower")):
        norm = float(getattr(calib, f"mag_norm_{sensor}_uT"))
        dip = float(getattr(calib, f"mag_dip_{sensor}_rad"))
        v[Calib.MAG_NORM + k] = norm if math.isfinite(norm) else 0.0
        v[Calib.MAG_DIP + k] = dip if math.isfinite(dip) else 0.0
        norm_std = float(getattr(calib, f"mag_norm_std_{sensor}_uT"))
        dip_std = float(getattr(calib, f"mag_dip_std_{sensor}_rad"))
        if math.isfinite(norm_std) and math.isfinite(dip_std) and norm > 0.0:
            v[Calib.GATE_NORM + k] = max(MIN_GATE_NORM, GATE_SIGMAS * norm_std / norm)
            v[Calib.GATE_DIP + k] = max(MIN_GATE_DIP_RAD, GATE_SIGMAS * dip_std)
    return v
