"""Aligned mounting: both sensors' headings about the arm's long axis from the elbow's hinge.

The still pose (:mod:`threedarm_gui.core.still_pose`) fixes each sensor-to-segment rotation
only up to a turn about the vertical, which in the pose is the long axis of both segments:
gravity gives each sensor's tilt, and ``s2s = tilt``. The two magnetometers then disagree
on the heading by Δ = h_L − h_U, which the still pose calls the forearm's hard iron
(``lower_heading_offset_rad``). A strap turned by φ about the forearm's long axis gives the
same Δ; taken for hard iron, the forearm's magnetometer is trusted with the wrong north,
and once the forearm leaves the vertical the error turns the forearm about the vertical
(10° → about 4 cm at the wrist). The gyroscopes see what the magnetometers cannot.

**Relative heading.** At the pose both segment frames coincide with GB (elbow straight,
pronation zero by definition), so the lower-to-upper sensor rotation there is
``q_UL0 = s2s_U* ⊗ s2s_L``. With the forearm's strap turned by φ the true
``s2s_L = Rz(φ) ⊗ tilt_L``, i.e.

    q_UL0(φ) = s2s_U* ⊗ Rz(φ) ⊗ s2s_L = Rot(u, φ) ⊗ q_UL0(0),    u = s2s_U*·z,

``u`` the vertical of the pose in upper-sensor axes. Integrating both bias-corrected gyros
from the pose (W: the upper sensor's frame there), ``q_UL(t; φ) = q_WU(t)* ⊗ q_UL0(φ) ⊗
q_L0L(t) = Rot(u(t), φ) ⊗ q_UL(t; 0)`` with ``u(t) = q_WU(t)*·u`` the pose's vertical as the
upper sensor sees it at ``t``. The elbow is a 2-DoF joint (flexion about ``j1`` fixed in
the upper arm, pronation about ``j2`` fixed in the forearm), so the relative rate

    ω_rel(t; φ) = R_UL(t; φ)·ω_L − ω_U

lies in the plane of ``j1`` and ``R_UL(t; φ)·j2`` (:mod:`~threedarm_gui.core.swing_calibration.
joint_axis`). A wrong φ turns the forearm about ``u(t)``: while the upper arm hangs
(``u(t)`` constant) that is the same as a turned ``j1`` and a pronation offset, invisible;
once the upper arm tilts while the elbow moves, no fixed ``j1`` explains the rates, and φ is
observable (the same constraint finds the heading offset between two 6D orientations in
Laidig, Müller & Seel 2017). ``j1``, ``j2`` and φ are fitted together by robust least
squares of ``e(t) = ω_rel(t; φ)·n̂(t)``, ``n = j1 × R_UL(t; φ)·j2``, with the prior on ``j2``
(the forearm's long axis from the pose) of the swing path.

**Clock lag.** Two BLE links stamp the same instant 10–60 ms apart. The forearm reading at
upper time ``t`` is the one stamped ``t + τ``; to first order ``R_UL ω_L`` becomes
``R_UL (ω_L + τ ω̇_L)`` (the forearm's own turn adds ``ω_L × ω_L = 0``) and ``R_UL j2``
becomes ``R_UL (j2 + τ ω_L × j2)``, so τ joins the fit as a sixth parameter, observable
whenever the forearm's rate changes. It is the aligned mode's ``lower_time_offset_s`` (the
swing calibration finds it from the swing instead).

**Upper heading.** In the segment frame the flexion axis is y: with ``v = s2s_U·j1`` the
turn ``δ = atan2(v_x, v_y)`` about the vertical takes it there (as the swing calibration's
elbow refinement does), and GB turns with it, so GB's x/y follow the elbow rather than the
upper strap.

**Applied:**

    s2s_U ← Rz(δ) ⊗ s2s_U,   s2s_L ← Rz(δ + φ) ⊗ s2s_L,   q_ENU_GB ← q_ENU_GB ⊗ Rz(δ)*,
    Δ ← Δ − φ.

Both segments are still the identity in GB at the pose: the forearm's segment there is
``(Rz(Δ − φ) q_ENU_GB Rz(δ)*)* ⊗ Rz(h_L) tilt_L ⊗ (Rz(δ + φ) tilt_L)* = Rz(δ) Rz(h_L − h_U −
Δ + φ) Rz(−φ) Rz(−δ) = 1``; only the split of Δ into strap and hard iron has changed. τ is
set as the calibration's ``lower_time_offset_s``. Each of δ, φ and τ is applied only when
it is at least twice its standard error (smaller, it is as likely the fit's noise), δ and φ
also only from ``min_correction_deg`` on, τ only when its standard error is at most
``max_lag_std_s``. A failed check keeps the still-pose calibration, except that τ is
still applied when the only failure is the upper heading's precision (δ and φ are not),
and δ and τ when it is φ's precision.

**Radio gaps.** The gyros cannot be integrated across a gap, and over BLE the first one
usually comes before the free movement (in the swing or the rest after it). A gap of one
sensor while the elbow holds still is bridged: the missing sensor's rates are the other's
turned by the relative orientation, which is held across it (checked by the relative rate
on both sides, :func:`bridge_still_elbow_gaps`; with a clock offset τ the held orientation
keeps the lag τ·ω of that moment). After a gap that is not bridged, each gap-free stretch
of at least ``MIN_STRETCH_S`` joins the fit with its own start: both accelerometers' mean
vertical over the stretch fixes the relative orientation there up to a turn ψ about the
vertical, a parameter of its own, observable as φ is. The later stretches pin down j1, j2
(so δ) and τ; φ comes from the stretch from the pose alone, since after a gap the
pronation's zero is lost (a turn ψ there is φ plus a pronation). When that stretch has no
elbow motion φ is not fitted, and δ and τ are still applied on their own checks.

Batch: :func:`aligned_calibration` (still pose, then this refinement over the session's
elbow motion: the rest nearest the still pose and the minute after it, looked for in the
first ``HEAD_S`` first); live: :class:`AlignedHeadingRefiner`. When a check fails (too little elbow
motion, too little upper-arm tilt while the elbow moved, a fit that does not explain the
data) the still-pose calibration is kept and the report says why.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.pipeline import STREAMING_FILTERS, TrackerConfig
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample, SensorStream
from threedarm_gui.core.small_least_squares import least_squares_lm
from threedarm_gui.core.swing_calibration.elbow_refinement import (
    MOVE_ELBOW,
    ElbowAxisLimits,
    ElbowAxisRefiner,
    ElbowAxisReport,
    ElbowCheckAdvice,
    elbow_axis_checks,
    nearest_pose_rest,
    turn_heading,
)
from threedarm_gui.core.swing_calibration.gap_bridge import (
    bad_rows,
    bridge_still_elbow_gaps,
    sensor_bad_rows,
)
from threedarm_gui.core.swing_calibration.joint_axis import (
    J2_PRIOR_RAD,
    MIN_RELATIVE_RATE_RAD_S,
    SMOOTH_S,
    joint_rates,
    relative_orientation,
    tangent_basis,
    unit,
)
from threedarm_gui.core.swing_calibration.joint_centre import MAX_CLOCK_OFFSET_S
from threedarm_gui.core.swing_calibration.phases import PhaseParams, integrate_gyro
from threedarm_gui.core.swing_calibration.quality import QualityCheck, at_most
from threedarm_gui.core.swing_calibration.signals import (
    SENSORS,
    CalibrationError,
    CommonGrid,
    moving_average,
    resample_streams,
)

Array = NDArray[np.float64]
_Z = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])

#: Fit at most this much data after the rest in the pose (s): the relative turn is
#: integrated from the gyros, whose residual bias and scale error add up.
MAX_FIT_S = 60.0
#: The batch refinement first looks this far (s) past the still pose: a rest (and the fit
#: window after it) found there ending MAX_FIT_S before the cut is the one the whole
#: session gives, far from where the cut could change the motion detection.
HEAD_S = 300.0
#: Correlation time (s) of the fit's residuals assumed for the standard errors.
COVARIANCE_CORR_S = 1.0
#: Typical size of the fit's parameters (j1, j2 tangents and φ in rad, τ in s).
X_SCALE = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.01])


@dataclass(frozen=True)
class AlignedHeadingLimits(ElbowAxisLimits):
    """The swing refinement's limits, plus the relative heading's (units in the names)."""

    max_heading_std_deg: float = 1.0
    max_relative_std_deg: float = 1.0
    max_heading_correction_deg: float = 30.0
    max_relative_heading_deg: float = 30.0
    #: Corrections smaller than this are not applied: on realistic sessions *without* strap
    #: errors (sway, soft tissue, patient swings, sensors on the skin; seeds 101–112, not the
    #: benchmark's) the fit still found up to 1.4° — a bias of the hinge model, larger than
    #: its own standard errors (0.1–0.8°) — and applying it made the wrist worse.
    min_correction_deg: float = 1.5
    #: The forearm's clock lag is applied only when pinned down this well (s) and found
    #: within ±``MAX_CLOCK_OFFSET_S`` (as the swing's estimate).
    max_lag_std_s: float = 0.004
    #: A correction (δ, φ or τ) is applied only when it is this many of its standard errors
    #: from zero: a smaller one is as likely the fit's noise as a real offset.
    min_significance: float = 2.0


#: The aligned mounting's advice: its headings come from how the sensors are strapped on.
ALIGNED_ADVICE = ElbowCheckAdvice(
    flexion_range="Not enough elbow motion to refine the headings (the elbow moved over "
    "{range_deg:.0f}°): {move}.",
    axis_precision="The elbow motion does not pin the elbow axis down well enough "
    "(±{std_deg:.1f}°): {move}.",
    axis_tilt="The elbow axis found is tilted {tilt_deg:.0f}° from across the upper arm: check "
    "that the upper sensor is strapped aligned with the arm.",
    heading_correction="The elbow axis is {correction_deg:.0f}° from the upper sensor's y axis: "
    "strap it aligned with the arm.",
)


@dataclass(frozen=True)
class HingeHeadingFit:
    """The joint-axis fit with the relative heading: ``j1_upper``, ``j2_lower`` (3,) unit
    axes; ``phi_rad`` φ; ``lag_s`` τ, how much later the forearm sensor stamps the same
    instant (s, ``BodyCalibration.lower_time_offset_s``); ``cov`` (6, 6) covariance of the
    parameters (j1 tangent 2, j2 tangent 2, φ in rad, τ in s); residual and signal RMS
    (rad/s); ``flexion_range_deg``; ``n`` samples."""

    j1_upper: Array
    j2_lower: Array
    phi_rad: float
    lag_s: float
    cov: Array
    residual_rms_rad_s: float
    signal_rms_rad_s: float
    flexion_range_deg: float
    n: int
    #: Gap-free stretches the fit used (the one from the pose, if it had elbow motion, and
    #: those after radio gaps).
    stretches: int = 1
    #: False when the stretch from the pose had too little elbow motion: φ is then 0 with
    #: an infinite variance.
    phi_fitted: bool = True

    @property
    def relative_residual(self) -> float:
        return self.residual_rms_rad_s / max(self.signal_rms_rad_s, 1e-9)


@dataclass
class AlignedHeadingReport(ElbowAxisReport):
    """:class:`ElbowAxisReport` (``heading_correction_deg`` δ: GB and the upper sensor) plus
    ``relative_heading_deg`` φ (the forearm sensor's turn about the long axis relative to
    the upper one), its standard error ``relative_std_deg``, ``hinge_fit`` the fit
    (None when it could not run) and ``applied``: whether δ and φ were applied (each only
    from ``min_correction_deg`` on); ``lower_time_offset_s`` τ with its standard error and
    ``lag_applied`` (only when pinned down, ``max_lag_std_s``)."""

    relative_heading_deg: float = float("nan")
    relative_std_deg: float = float("nan")
    applied: tuple[bool, bool] = (False, False)
    lower_time_offset_s: float = float("nan")
    lower_time_offset_std_s: float = float("nan")
    lag_applied: bool = False
    hinge_fit: HingeHeadingFit | None = None


def _rotate_about(u: Array, angle: float | Array, x: Array) -> Array:
    """Rodrigues: rows of ``x`` (N, 3) turned by ``angle`` (rad, scalar or (N,)) about the
    unit rows of ``u``."""
    ang = np.asarray(angle, dtype=np.float64)
    c = np.cos(ang)[..., None] if ang.ndim else math.cos(float(ang))
    s = np.sin(ang)[..., None] if ang.ndim else math.sin(float(ang))
    dot = np.einsum("ni,ni->n", u, x)[:, None]
    out: Array = x * c + np.cross(u, x) * s + u * dot * (1.0 - c)
    return out


@dataclass(frozen=True)
class HingeSegment:
    """A stretch of the session after a radio gap, for :func:`fit_hinge_heading`.

    ``gyr_upper`` / ``gyr_lower`` (N, 3) bias-corrected rad/s on the fit's grid; ``q_ul0``
    (4,) the relative orientation at its first sample and ``up_upper`` (3,) the vertical
    there in upper-sensor axes, both from the accelerometers (:func:`segment_anchor`): the
    gyros cannot be integrated across the gap, and gravity fixes ``q_ul0`` only up to a turn
    about the vertical, which the fit finds as a parameter of the stretch's own (the elbow's
    hinge makes it observable, as φ)."""

    gyr_upper: Array
    gyr_lower: Array
    q_ul0: Array
    up_upper: Array


def segment_anchor(
    gyr_upper: Array, gyr_lower: Array, acc_upper: Array, acc_lower: Array, dt: float
) -> tuple[Array, Array]:
    """(q_ul0 (4,), up_upper (3,)) at the first sample of a stretch for :class:`HingeSegment`
    from its bias-corrected rates (N, 3, rad/s) and specific forces (N, 3, m/s²): each
    sensor's mean specific force over the stretch, turned back to its first sample by the
    gyro, is its vertical there (the arm's own accelerations average out: their mean is the
    change of velocity over the stretch's duration), and ``q_ul0`` is the least turn taking
    the forearm's vertical onto the upper's (right up to the turn about the vertical)."""
    up_u = unit(np.mean(qt.rotate(integrate_gyro(gyr_upper, dt), acc_upper), axis=0))
    up_l = unit(np.mean(qt.rotate(integrate_gyro(gyr_lower, dt), acc_lower), axis=0))
    return qt.shortest_arc(up_l, up_u), up_u


#: A stretch after a gap joins the fit only with this much elbow motion (samples above
#: ``MIN_RELATIVE_RATE_RAD_S``), as the fit as a whole.
MIN_MOTION_SAMPLES = 50
#: Turns tried for a later stretch's heading before the joint fit (its least-squares start).
_PSI_GRID = np.radians(np.arange(0.0, 360.0, 15.0))


def _huber_cost(e: Array, k: float) -> float:
    """Σ ρ(e) of Huber's loss with threshold ``k`` (quadratic inside, linear outside)."""
    a = np.abs(e)
    return float(np.sum(np.where(a <= k, 0.5 * a**2, k * (a - 0.5 * k))))


@dataclass
class _Stretch:
    """One stretch's samples with elbow motion, ready for the residuals."""

    w_u: Array
    v_l: Array
    u_t: Array
    q_ul: Array
    dv_l: Array
    w_l: Array
    rate0: Array


def _stretch(
    gyr_upper: Array, gyr_lower: Array, q_ul0: Array, up_upper: Array, dt: float
) -> _Stretch:
    q_ul = relative_orientation(gyr_upper, gyr_lower, dt, q_ul0)
    q_wu = integrate_gyro(gyr_upper, dt)
    u_t = qt.rotate(qt.conjugate(q_wu), np.broadcast_to(unit(up_upper), gyr_upper.shape))
    n_smooth = max(1, round(SMOOTH_S / dt))
    w_u = moving_average(gyr_upper, n_smooth)
    w_l = moving_average(gyr_lower, n_smooth)
    v_l = qt.rotate(q_ul, w_l)  # R_UL(t; 0)·ω_L
    # The forearm's reading at upper time t is the one stamped t + τ: to first order
    # R_UL ω_L gains τ R_UL ω̇_L (the forearm's own turn ω_L × ω_L vanishes) and the
    # forearm axis R_UL j2 gains τ R_UL (ω_L × j2).
    dv_l = qt.rotate(q_ul, np.gradient(w_l, dt, axis=0))
    rate0 = np.linalg.norm(v_l - w_u, axis=1)
    use = rate0 > MIN_RELATIVE_RATE_RAD_S
    return _Stretch(w_u[use], v_l[use], u_t[use], q_ul[use], dv_l[use], w_l[use], rate0[use])


def fit_hinge_heading(
    gyr_upper: Array,
    gyr_lower: Array,
    q_ul0: Array,
    up_upper: Array,
    dt: float,
    j1_init: Array,
    j2_init: Array,
    *,
    huber_rad_s: float = 0.05,
    later: Sequence[HingeSegment] = (),
) -> HingeHeadingFit:
    """Fit ``j1``, ``j2``, the relative heading φ at the pose and the forearm's clock lag τ
    (see the module doc).

    ``gyr_upper`` / ``gyr_lower`` (N, 3) bias-corrected rad/s on one grid of step ``dt``,
    sample 0 in the pose; ``q_ul0`` (4,) the relative orientation there for φ = 0;
    ``up_upper`` (3,) the pose's vertical in upper-sensor axes; ``j1_init`` / ``j2_init``
    (3,) the flexion axis (upper axes) and forearm long axis (lower axes, also the prior).
    ``later``: stretches after radio gaps (same grid step), each with a heading turn of its
    own fitted too; they pin down j1, j2 and τ, not φ (which is defined at the pose). When
    the stretch from the pose has too little elbow motion, φ is not fitted: it is returned
    as 0 with an infinite variance. Raises :class:`CalibrationError` when too few samples
    show elbow motion.
    """
    first = _stretch(gyr_upper, gyr_lower, q_ul0, up_upper, dt)
    rest = [_stretch(g.gyr_upper, g.gyr_lower, g.q_ul0, g.up_upper, dt) for g in later]
    rest = [r for r in rest if len(r.rate0) >= MIN_MOTION_SAMPLES]
    fit_phi = len(first.rate0) >= MIN_MOTION_SAMPLES
    parts = ([first] if fit_phi else []) + rest
    if sum(len(r.rate0) for r in parts) < MIN_MOTION_SAMPLES:
        raise CalibrationError(f"not enough elbow motion to find the elbow axis: {MOVE_ELBOW}")

    def cat(name: str) -> Array:
        out: Array = np.concatenate([getattr(r, name) for r in parts])
        return out

    w_u, v_l, u_t, q_use = cat("w_u"), cat("v_l"), cat("u_t"), cat("q_ul")
    dv_l, w_l, rate0 = cat("dv_l"), cat("w_l"), cat("rate0")
    # Which parameter turns each sample about its vertical: φ (index 4) for the stretch
    # from the pose, 6 + k for the k-th later one.
    turn_index = np.concatenate(
        [np.full(len(r.rate0), 4 if (fit_phi and i == 0) else 6 + i - int(fit_phi))
         for i, r in enumerate(parts)]
    )  # fmt: skip
    n_par = 6 + len(rest)
    free = np.ones(n_par, dtype=bool)
    free[4] = fit_phi
    j1_0, j2_0 = unit(np.asarray(j1_init, float)), unit(np.asarray(j2_init, float))
    b1, b2 = tangent_basis(j1_0), tangent_basis(j2_0)
    n_corr = max(1, round(0.1 / dt))  # one independent sample per 0.1 s (as joint_axis)
    prior_w = huber_rad_s * math.sqrt(n_corr) / J2_PRIOR_RAD

    def axes(p: Array) -> tuple[Array, Array]:
        return unit(j1_0 + b1 @ p[:2]), unit(j2_0 + b2 @ p[2:4])

    def forearm_axis(j2: Array, p: Array) -> Array:
        """R_UL(t; φ, τ)·j2 (N, 3), upper-sensor axes."""
        m = qt.rotate(q_use, j2 + float(p[5]) * np.cross(w_l, j2))
        return _rotate_about(u_t, p[turn_index], m)

    def plane_distance(p: Array) -> Array:
        j1, j2 = axes(p)
        w_rel = _rotate_about(u_t, p[turn_index], v_l + float(p[5]) * dv_l) - w_u
        m = forearm_axis(j2, p)
        n = np.cross(j1, m)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
        out: Array = np.einsum("ni,ni->n", w_rel, n)
        return out

    x = np.zeros(n_par)
    for k in range(len(rest)):  # each later stretch's turn: start from the best of a grid
        sel = turn_index == 6 + k
        costs = []
        for psi in _PSI_GRID:
            x[6 + k] = psi
            costs.append(_huber_cost(plane_distance(x)[sel], huber_rad_s))
        x[6 + k] = _PSI_GRID[int(np.argmin(costs))]
    scale = np.concatenate([X_SCALE, np.full(len(rest), 0.1)])[free]
    sqrt_w = np.ones(len(w_u))
    for _ in range(3):  # Huber by iteratively reweighted least squares

        def residuals(q: Array, sw: Array = sqrt_w) -> Array:
            p = x.copy()
            p[free] = q
            return np.concatenate([sw * plane_distance(p), prior_w * p[2:4]])

        sol = least_squares_lm(residuals, x[free], x_scale=scale)
        x[free] = sol.x
        a = np.abs(plane_distance(x))
        sqrt_w = np.sqrt(np.where(a <= huber_rad_s, 1.0, huber_rad_s / np.maximum(a, 1e-12)))
    j1, j2 = axes(x)
    e = plane_distance(x)
    jac = np.asarray(sol.jac)
    # The residuals of smooth movement stay correlated over about a second (model and
    # drift errors, not sensor noise): one independent sample per COVARIANCE_CORR_S.
    n_cov = max(1, round(COVARIANCE_CORR_S / dt))
    sigma2 = n_cov * float(np.sum(e**2)) / max(len(e) - int(free.sum()), 1)
    cov = np.full((6, 6), np.inf)
    try:
        full = sigma2 * np.linalg.inv(jac.T @ jac)
        idx = np.flatnonzero(free[:6])
        cov[np.ix_(idx, idx)] = full[: len(idx), : len(idx)]
        if not fit_phi:
            cov[4, :] = cov[:, 4] = 0.0
            cov[4, 4] = np.inf
    except np.linalg.LinAlgError:
        pass
    w_rel = _rotate_about(u_t, x[turn_index], v_l + float(x[5]) * dv_l) - w_u
    j2_up = forearm_axis(j2, x)
    flex_rate, _ = joint_rates(w_rel, j1, j2_up)
    # Only the samples with motion are kept, so the integrated angle is a lower bound of
    # the range (the slow ends of a movement are left out).
    flex = np.cumsum(flex_rate) * dt
    return HingeHeadingFit(
        j1_upper=j1,
        j2_lower=j2,
        phi_rad=float(x[4]),
        lag_s=float(x[5]),
        cov=cov,
        residual_rms_rad_s=float(np.sqrt(np.mean(e**2))),
        signal_rms_rad_s=float(np.sqrt(np.mean(rate0**2))),
        flexion_range_deg=float(np.degrees(np.ptp(flex))),
        n=len(e),
        stretches=len(parts),
        phi_fitted=fit_phi,
    )


def _upper_heading(
    calibration: BodyCalibration, fit: HingeHeadingFit
) -> tuple[float, float, float]:
    """δ (rad) turning the flexion axis onto segment y about z, its standard error (rad,
    from the fit's covariance), and the axis's tilt from the horizontal (deg)."""
    r = qt.to_matrix(calibration.upper_sensor_to_segment)
    v = r @ fit.j1_upper
    if v[1] < 0.0:
        v = -v
    h2 = float(v[0] ** 2 + v[1] ** 2)
    delta = math.atan2(float(v[0]), float(v[1]))
    # dδ/dj1 = Rᵀ (v_y, −v_x, 0)/h², and j1 = unit(j1_0 + B a): dj1/da ≈ B (first order).
    grad_j1 = r.T @ (np.array([v[1], -v[0], 0.0]) / max(h2, 1e-12))
    b1 = tangent_basis(unit(qt.rotate(qt.conjugate(calibration.upper_sensor_to_segment), _Y)))
    g = grad_j1 @ b1
    std = math.sqrt(max(float(g @ fit.cov[:2, :2] @ g), 0.0))
    tilt = math.degrees(math.asin(min(1.0, abs(float(v[2])) / math.sqrt(float(v @ v)))))
    return delta, std, tilt


def turn_headings(
    calibration: BodyCalibration, delta_rad: float, phi_rad: float
) -> BodyCalibration:
    """The calibration with GB and both sensors turned by δ about the vertical, the forearm
    sensor by φ more, and the forearm's magnetic offset reduced by φ (module doc)."""
    turned = turn_heading(calibration, delta_rad)
    q_phi = qt.from_axis_angle(_Z, phi_rad)
    return dataclasses.replace(
        turned,
        lower_sensor_to_segment=qt.normalize(qt.multiply(q_phi, turned.lower_sensor_to_segment)),
        lower_heading_offset_rad=math.remainder(
            calibration.lower_heading_offset_rad - phi_rad, 2 * math.pi
        ),
    )


def _first_gap_after(grid: CommonGrid, k: int) -> int:
    """Index of the first bad row (:func:`~threedarm_gui.core.swing_calibration.gap_bridge.
    bad_rows`) at or after ``k`` (len(grid.t) when none)."""
    hits = np.flatnonzero(bad_rows(grid, k))
    return k + int(hits[0]) if hits.size else len(grid.t)


#: A stretch between radio gaps joins the fit from this long on (s): its anchor averages the
#: accelerometers over it (:func:`segment_anchor`).
MIN_STRETCH_S = 3.0


def later_stretches(
    grid: CommonGrid, k_from: int, k_stop: int, bias: dict[str, Array]
) -> list[HingeSegment]:
    """The gap-free stretches of at least ``MIN_STRETCH_S`` in rows ``k_from:k_stop``, each
    with its anchor from the accelerometers; ``bias`` each sensor's gyro bias (3,) rad/s."""
    if k_stop <= k_from:
        return []
    good = ~bad_rows(grid, k_from)[: k_stop - k_from]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], good.astype(np.int8), [0]])))
    out = []
    for a, b in zip(edges[::2] + k_from, edges[1::2] + k_from, strict=True):
        if (b - a) * grid.dt < MIN_STRETCH_S:
            continue
        w_u = grid.gyr[UPPER][a:b] - bias[UPPER]
        w_l = grid.gyr[LOWER][a:b] - bias[LOWER]
        q0, up = segment_anchor(w_u, w_l, grid.acc[UPPER][a:b], grid.acc[LOWER][a:b], grid.dt)
        out.append(HingeSegment(w_u, w_l, q0, up))
    return out


def _anchor(
    calibration: BodyCalibration, w_u: Array, w_l: Array, acc_u: Array, dt: float
) -> tuple[Array, Array]:
    """The relative orientation q_UL (4,) and the vertical (3,, upper axes) at the first
    sample of a rest in the pose, such that the rest's *mean* relative orientation is the
    calibration's ``s2s_U* ⊗ s2s_L``: the still pose describes the mean pose, and the arm
    sways a few tenths of a degree about it (anchoring on one instant would take that sway
    for a heading). ``w_u`` / ``w_l`` (K, 3) bias-corrected rates and ``acc_u`` (K, 3) the
    upper accelerometer over the rest."""
    q0 = qt.multiply(
        qt.conjugate(calibration.upper_sensor_to_segment), calibration.lower_sensor_to_segment
    )
    a_k = integrate_gyro(w_u, dt)  # upper sensor at k relative to the rest's first sample
    b_k = integrate_gyro(w_l, dt)
    # q_UL(k) = A_k* ⊗ X ⊗ B_k; with X = q0 ⊗ M*, M the mean of q0* ⊗ A_k* ⊗ q0 ⊗ B_k, the
    # mean of q_UL(k) is q0 to first order in the sway.
    m = qt.average(qt.multiply(qt.multiply(qt.conjugate(q0), qt.conjugate(a_k)),
                               qt.multiply(q0, b_k)))  # fmt: skip
    x = qt.normalize(qt.multiply(q0, qt.conjugate(m)))
    up = unit(np.mean(qt.rotate(a_k, acc_u), axis=0))  # mean gravity direction, first frame
    return x, up


def _rest_bias(grid: CommonGrid, a: int, b: int) -> dict[str, Array]:
    """Each sensor's gyro bias (3,) rad/s: its mean rate over the rest ``a:b``, leaving out
    its own gap rows (interpolated) and bad readings. The whole rest, even when a gap in it
    moves the integration's start past the gap: the arm sways in a still pose, and over a
    shorter part the sway's net turn enters the mean (a 0.3 s gap 7 s into a 10 s pose:
    the relative orientation drifted by degrees a minute later, and a forearm turn was
    found where there was none)."""
    out = {}
    for s in SENSORS:
        good = ~sensor_bad_rows(grid, s, a)[: b - a]
        rows = grid.gyr[s][a:b][good] if good.any() else grid.gyr[s][a:b]
        out[s] = rows.mean(axis=0)
    return out


def _last_bad_before(grid: CommonGrid, b: int) -> int:
    """One past the last bad row (gap or non-finite) before ``b`` (0 when none)."""
    hits = np.flatnonzero(bad_rows(grid)[:b])
    return int(hits[-1]) + 1 if hits.size else 0


#: The check on the upper heading's precision (``elbow_axis_checks``).
UPPER_PRECISION_CHECK = "elbow_axis_precision"
#: The check on the relative heading φ's precision.
RELATIVE_PRECISION_CHECK = "relative_heading_precision"


def refine_aligned_on_grid(
    calibration: BodyCalibration,
    grid: CommonGrid,
    t_from: float,
    limits: AlignedHeadingLimits | None = None,
    phase_params: PhaseParams | None = None,
    max_fit_s: float = MAX_FIT_S,
) -> tuple[BodyCalibration, AlignedHeadingReport]:
    """:func:`refine_aligned_heading` on streams already on a :class:`CommonGrid`."""
    lim = limits or AlignedHeadingLimits()
    pp = phase_params or PhaseParams()
    report = AlignedHeadingReport()
    add = report.checks.add
    k_from = grid.index(t_from)
    anchor = nearest_pose_rest(grid, calibration, lim, pp, k_from, report, "still pose")
    if anchor is None:
        return calibration, report
    a, b = anchor
    bias = _rest_bias(grid, a, b)
    k_stop = min(len(grid.t), b + round(max_fit_s / grid.dt))
    k_end = min(_first_gap_after(grid, a), k_stop)
    if k_end <= b:  # a gap or a bad sample within the rest itself: start from a later one
        a = max(a, _last_bad_before(grid, b))
        k_end = min(_first_gap_after(grid, b), k_stop)
        if b - a < 2:
            msg = "The rest in the still pose has a radio gap or bad samples."
            add(QualityCheck("elbow_anchor", False, 0.0, lim.min_anchor_s, "s", msg))
            return calibration, report
    w_u = grid.gyr[UPPER][a:k_stop] - bias[UPPER]
    w_l = grid.gyr[LOWER][a:k_stop] - bias[LOWER]
    s2s_u, s2s_l = calibration.upper_sensor_to_segment, calibration.lower_sensor_to_segment
    q_ul0, up_u = _anchor(calibration, w_u[: b - a], w_l[: b - a], grid.acc[UPPER][a:b], grid.dt)
    # One sensor's short gaps while the elbow holds still (the swing, rests) do not end the
    # stretch from the pose, where φ is seen: the arm keeps its shape across them.
    k_end = bridge_still_elbow_gaps(grid, a, k_stop, w_u, w_l, q_ul0)
    w_u, w_l = w_u[: k_end - a], w_l[: k_end - a]
    j1_init = qt.rotate(qt.conjugate(s2s_u), _Y)
    j2_init = qt.rotate(qt.conjugate(s2s_l), _Z)
    # Past a radio gap the gyros cannot be integrated on: the stretches after it join the
    # fit with their own heading turn (they pin down the axes and τ; φ comes from the
    # stretch from the pose). On realistic sessions with outages the first gap came before
    # the free movement, and a fit ending there refused.
    later = later_stretches(grid, k_end, k_stop, bias)
    try:
        fit = fit_hinge_heading(w_u, w_l, q_ul0, up_u, grid.dt, j1_init, j2_init, later=later)
    except (CalibrationError, np.linalg.LinAlgError, ValueError) as exc:
        add(
            QualityCheck(
                "elbow_flexion_range", False, 0.0, lim.min_flexion_range_deg, "deg",
                f"Not enough elbow motion to refine the headings ({exc}).",
            )
        )  # fmt: skip
        return calibration, report
    report.hinge_fit = fit
    delta, std, tilt = _upper_heading(calibration, fit)
    report.heading_correction_deg = math.degrees(delta)
    report.heading_std_deg = math.degrees(std)
    report.axis_tilt_deg = tilt
    report.relative_heading_deg = math.degrees(fit.phi_rad)
    report.relative_std_deg = math.degrees(math.sqrt(max(float(fit.cov[4, 4]), 0.0)))
    if fit.phi_fitted:
        why = (f"(±{report.relative_std_deg:.1f}°): {MOVE_ELBOW} with the arm raised in "
               "different directions.")  # fmt: skip
    else:
        why = (f"(the elbow hardly moved before the first radio gap): {MOVE_ELBOW} with the "
               "arm raised in different directions, right after the still pose.")  # fmt: skip
    relative_precision = at_most(
        RELATIVE_PRECISION_CHECK, report.relative_std_deg, lim.max_relative_std_deg, "deg",
        f"The forearm sensor's heading is not pinned down {why}",
    )  # fmt: skip
    for check in elbow_axis_checks(
        lim,
        ALIGNED_ADVICE,
        flexion_range_deg=fit.flexion_range_deg,
        heading_std_deg=report.heading_std_deg,
        relative_residual=fit.relative_residual,
        axis_tilt_deg=tilt,
        heading_correction_deg=report.heading_correction_deg,
        more_precision=[relative_precision],
    ):
        add(check)
    add(
        at_most(
            "relative_heading", abs(report.relative_heading_deg),
            lim.max_relative_heading_deg, "deg",
            f"The forearm sensor is turned {abs(report.relative_heading_deg):.0f}° about the "
            "forearm against the upper one: strap both aligned with the arm.",
        )
    )  # fmt: skip
    # When the upper heading δ alone is not pinned down, the clock offset τ, which has its own
    # check, is still used (a file's refinement is not retried; live, the report is not ok
    # and the refiner waits for more elbow motion): on realistic sessions dropping it had
    # cost up to 2.7° RMS of pronation. φ is not: with the elbow axis loose its standard error
    # is optimistic (3.5 ± 0.4° found on a session without strap errors). When φ alone is
    # not pinned down (little elbow motion before the first radio gap), δ and τ are used.
    failed = {c.name for c in report.checks.checks if not c.passed and c.severity == "error"}
    if failed - {UPPER_PRECISION_CHECK, RELATIVE_PRECISION_CHECK}:
        return calibration, report
    upper_pinned = UPPER_PRECISION_CHECK not in failed
    relative_pinned = not failed
    report.lower_time_offset_s = fit.lag_s
    report.lower_time_offset_std_s = math.sqrt(max(float(fit.cov[5, 5]), 0.0))
    # The grid holds the raw stamps, so τ replaces the calibration's offset (0 from the
    # still pose); a lag not pinned down is left out rather than refusing the headings.
    report.lag_applied = (
        report.lower_time_offset_std_s <= lim.max_lag_std_s
        and abs(fit.lag_s) <= MAX_CLOCK_OFFSET_S
        and abs(fit.lag_s) >= lim.min_significance * report.lower_time_offset_std_s
    )
    if report.lag_applied:
        calibration = dataclasses.replace(calibration, lower_time_offset_s=fit.lag_s)
    k = lim.min_significance
    floor = math.radians(lim.min_correction_deg)
    delta_used = delta if upper_pinned and abs(delta) >= max(floor, k * std) else 0.0
    phi_std = math.sqrt(max(float(fit.cov[4, 4]), 0.0))
    pinned = relative_pinned and abs(fit.phi_rad) >= max(floor, k * phi_std)
    phi_used = fit.phi_rad if pinned else 0.0
    report.applied = (delta_used != 0.0, phi_used != 0.0)
    if delta_used == 0.0 and phi_used == 0.0:
        return calibration, report
    return turn_headings(calibration, delta_used, phi_used), report


def refine_aligned_heading(
    calibration: BodyCalibration,
    streams: dict[str, SensorStream],
    t_from: float,
    *,
    limits: AlignedHeadingLimits | None = None,
    phase_params: PhaseParams | None = None,
) -> tuple[BodyCalibration, AlignedHeadingReport]:
    """Refine an aligned (still-pose) calibration from the elbow motion after ``t_from`` (s).

    ``streams``: ``upper`` and ``lower`` containing, at or before ``t_from``, a rest in the
    still pose (at least ``limits.min_anchor_s``), then movement with elbow flexion while
    the upper arm changes direction. Returns the refined calibration and the report; when
    a check fails the calibration is returned unchanged and ``report.reason`` says why,
    except when only the upper heading is not pinned down (``UPPER_PRECISION_CHECK``): the
    forearm's clock offset τ is then applied (by its own check), δ and φ not; and when only
    φ is not (``RELATIVE_PRECISION_CHECK``, e.g. no elbow motion before the first radio gap):
    δ and τ are applied by their own checks, φ not.
    """
    # The fit uses the rest in the pose nearest to t_from and at most MAX_FIT_S after it:
    # look for it in the session's start first (a shift's session would otherwise be
    # resampled whole), and in the whole session only when it is not there.
    head_end = t_from + HEAD_S
    if any(float(st.t[-1]) > head_end for st in streams.values() if len(st)):
        head = {name: st.until(head_end) for name, st in streams.items()}
        grid = resample_streams(head, with_mag=False)  # the refinement uses no magnetometer
        cal, report = refine_aligned_on_grid(calibration, grid, t_from, limits, phase_params)
        if _decided_in(report, head_end):
            return cal, report
    grid = resample_streams(streams, with_mag=False)
    return refine_aligned_on_grid(calibration, grid, t_from, limits, phase_params)


def _decided_in(report: AlignedHeadingReport, head_end: float) -> bool:
    """The refinement on the samples before ``head_end`` (s) is the whole session's: its
    rest and the fit window after it end at least MAX_FIT_S before the cut (a later rest
    would be farther from the still pose than the one found)."""
    if not math.isfinite(report.t_anchor):
        return False
    rest_s = report.checks.by_name("elbow_anchor").measured
    return report.t_anchor + rest_s + 2 * MAX_FIT_S <= head_end


def aligned_calibration(
    streams: dict[str, SensorStream],
    *,
    upper_length_m: float,
    lower_length_m: float,
    side: str = "right",
    still_s: float = 10.0,
) -> tuple[BodyCalibration, AlignedHeadingReport]:
    """Batch aligned mode: the still-pose calibration of the first ``still_s`` seconds,
    refined from the session's elbow motion (:func:`refine_aligned_heading`); the
    still-pose calibration itself when the refinement is refused (the report says why).
    Raises ``StillPoseError`` as :func:`~threedarm_gui.core.still_pose.align_from_still_pose`.
    """
    from threedarm_gui.core.still_pose import align_from_still_pose

    cal = align_from_still_pose(
        streams, upper_length_m=upper_length_m, lower_length_m=lower_length_m, side=side,
        still_s=still_s,
    )  # fmt: skip
    t0 = min(float(streams[UPPER].t[0]), float(streams[LOWER].t[0]))
    try:
        return refine_aligned_heading(cal, streams, t0 + still_s)
    except CalibrationError as exc:
        report = AlignedHeadingReport()
        report.checks.add(QualityCheck("elbow_anchor", False, 0.0, 0.0, "s", str(exc)))
        return cal, report


class AlignedHeadingRefiner(ElbowAxisRefiner):
    """Live: :class:`ElbowAxisRefiner`'s buffering and retries with
    :func:`refine_aligned_heading`; feed it the samples from the end of the still pose on
    (the first ones in the pose).

    As in a file (``core.tracking_setup.refined_again``), the fit runs on the gyros the
    self-calibration corrected once their matrices are known (:meth:`use_gyro_matrices`):
    its attempts after that turn the buffered gyro readings (``M g``), and a refinement
    accepted before is fitted again on its samples turned. The calibration it returns keeps
    the raw readings' biases (the tracker applies ``ω = M (g − b)``) and no matrices (the
    caller's calibration has them)."""

    kept = "still-pose calibration"

    def __init__(self, calibration: BodyCalibration, **options: Any) -> None:
        super().__init__(calibration, **options)
        self.gyro_matrices: dict[str, Array] = {}
        self._accepted: dict[str, list[ImuSample]] | None = None

    def _refine(
        self, calibration: BodyCalibration, streams: dict[str, SensorStream], t_from: float
    ) -> tuple[BodyCalibration, ElbowAxisReport]:
        lim = self.limits if isinstance(self.limits, AlignedHeadingLimits) else None
        return refine_aligned_heading(calibration, streams, t_from, limits=lim)

    def _streams(self, buf: dict[str, list[ImuSample]]) -> dict[str, SensorStream]:
        out = super()._streams(buf)
        for name, m in self.gyro_matrices.items():
            if name in out:
                out[name] = out[name].gyro_turned(m)
        return out

    def _refined_on(self, buf: dict[str, list[ImuSample]]) -> None:
        if not self.gyro_matrices:  # kept to be fitted again once the matrices are known
            self._accepted = buf

    def use_gyro_matrices(self, matrices: dict[str, Array]) -> bool:
        """Fit on gyros corrected by ``matrices`` (sensor → (3, 3) ``M``) from now on.
        When a refinement was already accepted, fit it again on its samples turned: True
        when that was accepted too (the new :attr:`calibration` and :attr:`report`), False
        otherwise (the earlier one is kept)."""
        self.gyro_matrices = {k: np.asarray(v, dtype=np.float64) for k, v in matrices.items()}
        buf, t0, self._accepted = self._accepted, self._t0, None
        if self._state != "refined" or buf is None or t0 is None or not self.gyro_matrices:
            return False
        try:
            cal, rep = self._refine(self.swing_calibration, self._streams(buf), t0)
        except CalibrationError:
            return False
        if not rep.ok:
            return False
        self.refined, self.report = cal, rep
        return True


def refined_config(
    streams: dict[str, SensorStream], config: TrackerConfig
) -> tuple[TrackerConfig, AlignedHeadingReport | None]:
    """Batch: ``config`` with the aligned calibration refined from the elbow
    (:func:`aligned_calibration`) when it is in aligned mode (no calibration) with an EKF
    filter, and the report; otherwise ``config`` unchanged and None (the per-sensor
    comparison filters keep the thesis's per-sensor still-pose reference)."""
    if config.calibration is not None or config.filter not in STREAMING_FILTERS:
        return config, None
    cal, report = aligned_calibration(
        streams, upper_length_m=config.upper_length_m, lower_length_m=config.lower_length_m,
        side=config.side, still_s=config.still_s,
    )  # fmt: skip
    return dataclasses.replace(config, calibration=cal), report
