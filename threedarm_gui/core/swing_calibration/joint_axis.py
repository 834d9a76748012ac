"""Elbow joint axes from the two gyroscopes (2-DoF joint-axis estimation after Seel et al.).

The elbow is a 2-DoF joint: flexion about an axis ``j1`` fixed in the upper arm, then
pronation about an axis ``j2`` fixed in the forearm (its long axis). With ``R_UL(t)`` the
orientation of the lower sensor relative to the upper sensor (takes lower-sensor vectors to
upper-sensor vectors), the relative angular velocity in upper-sensor axes is

    ω_rel = R_UL·ω_L − ω_U = ḟ·j1 + ṗ·R_UL·j2,

so it lies in the plane spanned by ``j1`` and ``R_UL·j2`` (for a hinge, ṗ = 0, it is parallel
to ``j1``: the constraint |ω_U × j1| = |ω_L × j2| of Seel et al. 2012). The axes are fitted by
robust least squares of the distance of ω_rel from that plane,

    e(t) = ω_rel · n̂(t),   n = j1 × R_UL·j2,

with a prior on ``j2`` (the forearm's long axis, known from the still pose) that keeps it
defined when the forearm does not pronate. ``R_UL(t)`` comes from integrating both
bias-corrected gyroscopes from a moment with a known relative orientation (the arm hanging in
the calibration pose).

That integration drifts: on the simulator by about a degree over a minute, as a gyro bias
of 0.04–0.2 °/s left after the rest's would, and the fitted flexion axis turns with it (0.6°
about the long axis on average, up to 1.4°, with standard errors of 0.1–0.2°: diagnosis
sessions, none of the benchmarks'; with the true ``R_UL`` it was within 0.03°).
:func:`fit_elbow_axes_and_biases` therefore fits both sensors' remaining biases ``b_U``,
``b_L`` with the axes (only what changes ``R_UL`` is seen: not a drift about ``j1``, nor a part
both sensors share). To first order a bias error turns each integrated
orientation, R'_WU(t) = exp([ε_U(t)]×) R_WU(t) with ε_U(t) = −∫₀ᵗ R_WU(s) ds · b_U (and
likewise ε_L in the lower sensor's start frame), so the relative orientation becomes

    R'_UL(t) = exp([ψ(t)]×) R_UL(t),   ψ(t) = R_WU(t)ᵀ (C_U(t) b_U − R_UL0 C_L(t) b_L),

with C(t) = ∫₀ᵗ R(s) ds, and the relative rate ω'_rel = R'_UL (ω_L − b_L) − (ω_U − b_U). The
linearised problem is solved, the gyroscopes are integrated again with the new biases, and
that is repeated once; the axes are then fitted on the corrected relative orientation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.swing_calibration.phases import integrate_gyro
from threedarm_gui.core.swing_calibration.signals import CalibrationError, moving_average

Array = NDArray[np.float64]

#: Samples whose |ω_rel| is below this (rad/s) carry only noise about the axes.
MIN_RELATIVE_RATE_RAD_S = 0.15
#: Smoothing of the gyroscopes before the fit (s): noise down, joint motion kept.
SMOOTH_S = 0.05
#: Prior standard deviation of j2 about the still-pose forearm axis (rad).
J2_PRIOR_RAD = math.radians(3.0)
#: Prior standard deviation of each gyro's bias left by the rest (rad/s): weak, so that the
#: motion decides (on the diagnosis sessions a prior of 0.1 or 1 °/s gave the same axes).
BIAS_PRIOR_RAD_S = math.radians(0.5)
#: The bias fit keeps one sample with elbow motion per this many seconds, the spacing at
#: which fit_elbow_axes takes samples as independent: on the diagnosis sessions the swing's
#: axis came out within 0.05° of the fit on every sample (0.10° off the truth at most with
#: either), at less cost.
BIAS_FIT_ROW_S = 0.1


@dataclass(frozen=True)
class JointAxisFit:
    """Fitted elbow axes and what the motion said about them.

    ``j1_upper`` (3,) unit flexion axis in upper-sensor axes; ``j2_lower`` (3,) unit
    pronation axis in lower-sensor axes; ``j1_cov`` (3, 3) covariance of ``j1_upper``;
    ``residual_rms_rad_s`` RMS of e(t) over the samples used, ``signal_rms_rad_s`` RMS of
    |ω_rel| over them; ``flexion_range_deg`` / ``pronation_range_deg`` the range of the
    integrated joint angles; ``flexion_rms_rad_s`` RMS flexion rate; ``n`` samples used.
    """

    j1_upper: Array
    j2_lower: Array
    j1_cov: Array
    residual_rms_rad_s: float
    signal_rms_rad_s: float
    flexion_range_deg: float
    pronation_range_deg: float
    flexion_rms_rad_s: float
    n: int

    @property
    def relative_residual(self) -> float:
        """Residual over signal (0 for data that fit the 2-DoF joint exactly)."""
        return self.residual_rms_rad_s / max(self.signal_rms_rad_s, 1e-9)


def relative_orientation(gyr_upper: Array, gyr_lower: Array, dt: float, q_ul0: Array) -> Array:
    """q_UL(t) (N, 4): lower-sensor to upper-sensor rotation from bias-corrected rates.

    ``gyr_upper`` / ``gyr_lower`` (N, 3) rad/s on one grid of step ``dt`` s; ``q_ul0`` (4,)
    the relative orientation at sample 0. q_UL(t) = q_WU(t)* ⊗ q_UL0 ⊗ q_L0L(t) with W the
    upper sensor's frame at sample 0.
    """
    q_wu = integrate_gyro(gyr_upper, dt)
    q_l0l = integrate_gyro(gyr_lower, dt)
    out: Array = qt.normalize(
        qt.multiply(qt.conjugate(q_wu), qt.multiply(np.asarray(q_ul0, dtype=np.float64), q_l0l))
    )
    return out


def tangent_basis(v: Array) -> Array:
    """Two orthonormal columns (3, 2) perpendicular to unit ``v``."""
    helper = np.eye(3)[int(np.argmin(np.abs(v)))]
    e1 = np.cross(v, helper)
    e1 /= np.linalg.norm(e1)
    out: Array = np.stack([e1, np.cross(v, e1)], axis=1)
    return out


def unit(v: Array) -> Array:
    out: Array = v / np.linalg.norm(v)
    return out


def joint_rates(omega_rel: Array, j1: Array, j2_in_upper: Array) -> tuple[Array, Array]:
    """Flexion and pronation rates (N,) rad/s: ω_rel ≈ ḟ·j1 + ṗ·(R_UL j2), least squares."""
    c = np.einsum("ni,i->n", j2_in_upper, j1)
    a1 = omega_rel @ j1
    a2 = np.einsum("ni,ni->n", omega_rel, j2_in_upper)
    det = np.maximum(1.0 - c**2, 1e-6)
    return (a1 - c * a2) / det, (a2 - c * a1) / det


def fit_elbow_axes(
    gyr_upper: Array,
    gyr_lower: Array,
    q_ul: Array,
    dt: float,
    j1_init: Array,
    j2_init: Array,
    *,
    huber_rad_s: float = 0.05,
) -> JointAxisFit:
    """Fit ``j1`` (upper-sensor axes) and ``j2`` (lower-sensor axes) to the relative rates.

    ``gyr_upper`` / ``gyr_lower`` (N, 3) bias-corrected rad/s and ``q_ul`` (N, 4) the relative
    orientation (see :func:`relative_orientation`), all on one grid of step ``dt``;
    ``j1_init`` (3,) the flexion axis expected from the calibration (the upper segment's y
    axis), ``j2_init`` (3,) the forearm's long axis from the still pose (also the prior).
    Raises :class:`CalibrationError` when too few samples show elbow motion.
    """
    from scipy.optimize import least_squares  # imported here: it is slow to import

    n_smooth = max(1, round(SMOOTH_S / dt))
    w_u = moving_average(gyr_upper, n_smooth)
    w_l = moving_average(gyr_lower, n_smooth)
    omega_rel = qt.rotate(q_ul, w_l) - w_u
    rate = np.linalg.norm(omega_rel, axis=1)
    use = rate > MIN_RELATIVE_RATE_RAD_S
    if np.count_nonzero(use) < 50:
        raise CalibrationError(
            "not enough elbow motion to find the elbow axis: bend and straighten the elbow a "
            "few times"
        )
    w_rel, q_use = omega_rel[use], q_ul[use]
    j1_0, j2_0 = unit(np.asarray(j1_init, float)), unit(np.asarray(j2_init, float))
    b1, b2 = tangent_basis(j1_0), tangent_basis(j2_0)
    # Neighbouring samples are correlated by the smoothing and the motion: one independent
    # sample per 0.1 s. The prior weighs a J2_PRIOR_RAD tilt like one noise-sized residual
    # of such an independent sample.
    n_corr = max(1, round(0.1 / dt))
    prior_w = huber_rad_s * math.sqrt(n_corr) / J2_PRIOR_RAD

    def axes(p: Array) -> tuple[Array, Array]:
        return unit(j1_0 + b1 @ p[:2]), unit(j2_0 + b2 @ p[2:])

    def plane_distance(p: Array) -> Array:
        j1, j2 = axes(p)
        n = np.cross(j1, qt.rotate(q_use, np.broadcast_to(j2, w_rel.shape)))
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
        out: Array = np.einsum("ni,ni->n", w_rel, n)
        return out

    # Huber by iteratively reweighted least squares (the prior stays quadratic).
    sqrt_w = np.ones(len(w_rel))
    x = np.zeros(4)
    for _ in range(3):

        def residuals(p: Array, sw: Array = sqrt_w) -> Array:
            return np.concatenate([sw * plane_distance(p), prior_w * p[2:]])

        sol = least_squares(residuals, x, x_scale=0.1)
        x = sol.x
        a = np.abs(plane_distance(x))
        sqrt_w = np.sqrt(np.where(a <= huber_rad_s, 1.0, huber_rad_s / np.maximum(a, 1e-12)))
    j1, j2 = axes(x)
    if j1 @ j1_0 < 0.0:  # an axis has no sign; keep the expected one
        j1 = -j1
    e = plane_distance(x)
    # Covariance of j1 from the Gauss-Newton normal matrix (correlated samples as above).
    jac = np.asarray(sol.jac)
    sigma2 = n_corr * float(np.sum(e**2)) / max(len(e) - 4, 1)
    try:
        cov_p = sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov_p = np.full((4, 4), np.inf)
    j1_cov = b1 @ cov_p[:2, :2] @ b1.T
    j2_up = qt.rotate(q_ul, np.broadcast_to(j2, omega_rel.shape))
    flex_rate, pron_rate = joint_rates(omega_rel, j1, j2_up)
    flex = np.cumsum(flex_rate) * dt
    pron = np.cumsum(pron_rate) * dt
    return JointAxisFit(
        j1_upper=j1,
        j2_lower=j2,
        j1_cov=j1_cov,
        residual_rms_rad_s=float(np.sqrt(np.mean(e**2))),
        signal_rms_rad_s=float(np.sqrt(np.mean(rate[use] ** 2))),
        flexion_range_deg=float(np.degrees(np.ptp(flex))),
        pronation_range_deg=float(np.degrees(np.ptp(pron))),
        flexion_rms_rad_s=float(np.sqrt(np.mean(flex_rate**2))),
        n=int(np.count_nonzero(use)),
    )


@dataclass(frozen=True)
class BiasCorrectedFit:
    """:func:`fit_elbow_axes_and_biases`' result: the axes ``fit`` (its ``j1_cov`` includes
    the biases' uncertainty), the corrected relative orientation ``q_ul`` (N, 4) and the
    biases (3,) rad/s each sensor's rates still had (subtract them from the rates given)."""

    fit: JointAxisFit
    q_ul: Array
    bias_upper_rad_s: Array
    bias_lower_rad_s: Array


@dataclass(frozen=True)
class _DriftRows:
    """The samples with elbow motion, linearised about the biases so far: ω_rel (M, 3),
    R_UL (M, 3, 3), R_UL·ω_L (M, 3) and ∂ψ/∂b_U, ∂ψ/∂b_L (M, 3, 3) each."""

    omega_rel: Array
    r_ul: Array
    r_ul_w_lower: Array
    dpsi_du: Array
    dpsi_dl: Array


def _row_step(dt: float) -> int:
    return max(1, round(BIAS_FIT_ROW_S / dt))


def _drift_rows(w_u: Array, w_l: Array, dt: float, q_ul0: Array, fit_from: int) -> _DriftRows:
    q_wu, q_l0l = integrate_gyro(w_u, dt), integrate_gyro(w_l, dt)
    q_ul = qt.normalize(qt.multiply(qt.conjugate(q_wu), qt.multiply(q_ul0, q_l0l)))
    r_wu, r_ul = qt.to_matrix(q_wu), qt.to_matrix(q_ul)
    c_u = np.cumsum(r_wu, axis=0) * dt  # C_U(t) = ∫ R_WU
    c_l = np.cumsum(qt.to_matrix(q_l0l), axis=0) * dt
    n_smooth = max(1, round(SMOOTH_S / dt))
    r_wl = np.einsum("nij,nj->ni", r_ul, moving_average(w_l, n_smooth))
    omega_rel = r_wl - moving_average(w_u, n_smooth)
    moving = np.linalg.norm(omega_rel, axis=1) > MIN_RELATIVE_RATE_RAD_S
    moving[:fit_from] = False
    if np.count_nonzero(moving) < 50:
        raise CalibrationError(
            "not enough elbow motion to find the elbow axis: bend and straighten the elbow a "
            "few times"
        )
    use = np.flatnonzero(moving)[:: _row_step(dt)]
    r_wu_t = np.swapaxes(r_wu[use], 1, 2)
    return _DriftRows(
        omega_rel[use],
        r_ul[use],
        r_wl[use],
        r_wu_t @ c_u[use],
        -r_wu_t @ (qt.to_matrix(q_ul0) @ c_l[use]),
    )


def _drift_distance(
    p: Array, rows: _DriftRows, j1_0: Array, j2_0: Array, b1: Array, b2: Array
) -> Array:
    """e(t) of the linearised problem; ``p``: j1, j2 tangents (2 + 2) in the bases ``b1``,
    ``b2`` (3, 2) about ``j1_0``, ``j2_0``, then b_U, b_L (3 + 3)."""
    j1 = unit(j1_0 + b1 @ p[:2])
    j2 = unit(j2_0 + b2 @ p[2:4])
    b_u, b_l = p[4:7], p[7:10]
    psi = rows.dpsi_du @ b_u + rows.dpsi_dl @ b_l
    j2_up = rows.r_ul @ j2
    j2_up = j2_up + np.cross(psi, j2_up)
    w = rows.omega_rel + np.cross(psi, rows.r_ul_w_lower) - rows.r_ul @ b_l + b_u
    n = np.cross(j1, j2_up)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    out: Array = np.einsum("ni,ni->n", w, n)
    return out


def fit_elbow_axes_and_biases(
    gyr_upper: Array,
    gyr_lower: Array,
    dt: float,
    q_ul0: Array,
    fit_from: int,
    j1_init: Array,
    j2_init: Array,
    *,
    huber_rad_s: float = 0.05,
    iterations: int = 2,
) -> BiasCorrectedFit:
    """The elbow axes and the gyro biases the rates still have (see the module docstring).

    ``gyr_upper`` / ``gyr_lower`` (N, 3) rad/s on one grid of step ``dt`` s, corrected by a
    first bias estimate, starting at a moment of known relative orientation ``q_ul0`` (4,);
    the fit uses the samples from index ``fit_from`` on; ``j1_init`` / ``j2_init`` as for
    :func:`fit_elbow_axes`. The biases are solved for with the axes, ``iterations`` times
    linearised (:func:`~threedarm_gui.core.small_least_squares.least_squares_lm`, on one
    sample per ``BIAS_FIT_ROW_S``); then :func:`fit_elbow_axes` runs on the corrected
    relative orientation, its ``j1_cov`` replaced by that of the fit with the biases (which
    includes their uncertainty). Raises :class:`CalibrationError` when too few samples show
    elbow motion.
    """
    from threedarm_gui.core.small_least_squares import least_squares_lm

    q_ul0 = np.asarray(q_ul0, dtype=np.float64)
    # One independent sample per 0.1 s, as fit_elbow_axes (rows are _row_step samples apart).
    n_corr = max(1, round(0.1 / (dt * _row_step(dt))))
    j1_0, j2_0 = unit(np.asarray(j1_init, float)), unit(np.asarray(j2_init, float))
    b1, b2 = tangent_basis(j1_0), tangent_basis(j2_0)
    prior = np.concatenate(
        [
            np.full(2, huber_rad_s * math.sqrt(n_corr) / J2_PRIOR_RAD),
            np.full(6, huber_rad_s * math.sqrt(n_corr) / BIAS_PRIOR_RAD_S),
        ]
    )
    bias_u, bias_l = np.zeros(3), np.zeros(3)
    x = np.zeros(10)
    j1_cov = np.full((3, 3), np.inf)
    for _ in range(iterations):
        rows = _drift_rows(gyr_upper - bias_u, gyr_lower - bias_l, dt, q_ul0, fit_from)
        x[4:] = 0.0  # the biases' steps from those already removed

        def distance(p: Array, r: _DriftRows = rows) -> Array:
            return _drift_distance(p, r, j1_0, j2_0, b1, b2)

        sqrt_w = np.ones(len(rows.omega_rel))
        for _ in range(3):  # Huber by iteratively reweighted least squares

            def residuals(p: Array, sw: Array = sqrt_w) -> Array:
                return np.concatenate([sw * distance(p), prior * p[2:]])

            sol = least_squares_lm(residuals, x, x_scale=0.1)
            x = sol.x
            a = np.abs(distance(x))
            sqrt_w = np.sqrt(np.where(a <= huber_rad_s, 1.0, huber_rad_s / np.maximum(a, 1e-12)))
        bias_u, bias_l = bias_u + x[4:7], bias_l + x[7:10]
        e = distance(x)
        sigma2 = n_corr * float(np.sum(e**2)) / max(len(e) - 10, 1)
        try:
            j1_cov = b1 @ (sigma2 * np.linalg.inv(sol.jac.T @ sol.jac))[:2, :2] @ b1.T
        except np.linalg.LinAlgError:
            j1_cov = np.full((3, 3), np.inf)
    w_u, w_l = gyr_upper - bias_u, gyr_lower - bias_l
    q_ul = relative_orientation(w_u, w_l, dt, q_ul0)
    fit = fit_elbow_axes(
        w_u[fit_from:], w_l[fit_from:], q_ul[fit_from:], dt, j1_init, j2_init,
        huber_rad_s=huber_rad_s,
    )  # fmt: skip
    return BiasCorrectedFit(dataclasses.replace(fit, j1_cov=j1_cov), q_ul, bias_u, bias_l)
