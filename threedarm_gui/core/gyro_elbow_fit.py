"""The forearm gyroscope's scale and cross-axis errors against the upper arm's, through the
elbow, where the field is not uniform.

The forearm turns about no point fixed in the room, so gravity alone cannot be its reference
(:mod:`~threedarm_gui.core.gyro_gravity_fit` is the upper arm's). The elbow is a point of
both segments: its specific force is one vector of the room seen in both sensors' axes,

    e_U = f_U + Γ_U o_E,      e_L = f_L + Γ_L o_L,      Γ = [ω̇]× + [ω]×²,

(``o_E`` the elbow in upper-sensor axes, ``o_L`` in forearm-sensor axes, m). With each
sensor's orientation over a window of ``WINDOW_S`` integrated from its start by its own gyro
(``ΔU`` from the upper gyro, already corrected; ``ΔL`` from ``ω_L = M (g − b)``), the vectors
``ΔU e_U`` and ``ΔL e_L`` are the same vector in the two sensors' axes at the window's start,
one fixed rotation ``Q`` apart over the whole window. ``Q`` is found per window in closed form
(Kabsch), and ``M``, ``o_E`` and ``o_L`` by Gauss-Newton on what is left. A wrong ``M`` turns
``ΔL`` away from ``ΔU`` as the forearm turns; the elbow's specific force, which changes
direction as the arm accelerates, shows it. ``M`` maps the gyro into the accelerometer's
axes.

The forearm's samples are taken at the upper sensor's instants (``lower_time_offset_s``
removed, linear interpolation between neighbouring samples). Frames and units: each sensor's
own axes; rates rad/s, accelerations m/s², points m, s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.block_jackknife import block_jackknife_std
from threedarm_gui.core.gyro_gravity_fit import rate_derivative
from threedarm_gui.core.samples import SensorStream

Array = NDArray[np.float64]

#: Length of each window (s): long enough for the forearm to turn, short enough that the
#: gyros' noise does not add up.
WINDOW_S = 1.0
#: At most this many windows, spread evenly (the fit's cost grows with them).
MAX_WINDOWS = 120
#: The least number of moving windows.
MIN_WINDOWS = 20
#: Most RMS of the window equations while moving, in units of their RMS at rest: on
#: realistic sessions the soft tissue's wobble of each sensor on its segment (1–2°, a few
#: mm) alone gave 1.6–2.4 with the matrix still within 0.6 % (held-out seeds).
MAX_RESIDUAL_RATIO = 3.0
#: Farthest the elbow may be from either sensor (m).
MAX_POINT_M = 0.6
N_PARAMS = 16  # M (9, row-major), o_E (3), o_L (3), δτ (s)
#: Rounds of re-sampling the forearm at the clock offset found so far.
CLOCK_ROUNDS = 3


@dataclass(frozen=True)
class ElbowFit:
    """``matrix`` ``M`` (3, 3) of the forearm gyro with jackknife standard errors ``std``,
    the elbow in upper- and forearm-sensor axes (``elbow_upper_m``, ``elbow_lower_m``,
    (3,)), ``windows`` used, the window equations' RMS moving and at rest (m/s²);
    ``reason`` non-empty when the fit is not to be used; the forearm's clock offset the fit
    found with it (``lower_time_offset_s``, as in ``BodyCalibration``)."""

    matrix: Array
    std: Array
    elbow_upper_m: Array
    elbow_lower_m: Array
    windows: int
    residual_rms_m_s2: float = math.nan
    noise_rms_m_s2: float = math.nan
    reason: str = ""
    lower_time_offset_s: float = math.nan


@dataclass(frozen=True)
class _Windows:
    """Per window (W, L) samples: upper ``fu``, rates ``wu`` (corrected), ``wud``; forearm
    ``fl``, ``gl`` (bias removed, not corrected), ``gld`` and the time derivatives ``fl_t``,
    ``gl_t`` (a small change of the clock offset to first order); ``du`` (W, L, 4) the upper
    sensor's turn since the window's start; ``dt`` the sample interval (s)."""

    fu: Array
    wu: Array
    wud: Array
    fl: Array
    gl: Array
    gld: Array
    fl_t: Array
    gl_t: Array
    du: Array
    dt: float

    def __len__(self) -> int:
        return int(self.fu.shape[0])

    def take(self, idx: NDArray[np.int64]) -> _Windows:
        return _Windows(self.fu[idx], self.wu[idx], self.wud[idx], self.fl[idx], self.gl[idx],
                        self.gld[idx], self.fl_t[idx], self.gl_t[idx], self.du[idx],
                        self.dt)  # fmt: skip


def _qmul(p: Array, q: Array) -> Array:
    """Hamilton products of quaternions ``[w, x, y, z]`` (…, 4) (written out: this runs on
    every sample of every window in each step of the fit)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [pw * qw - px * qx - py * qy - pz * qz,
         pw * qx + px * qw + py * qz - pz * qy,
         pw * qy - px * qz + py * qw + pz * qx,
         pw * qz + px * qy - py * qx + pz * qw], axis=-1,
    )  # fmt: skip


def _turns(w: Array, dt: float) -> Array:
    """Quaternions (W, L, 4) of the turn since each window's start from body rates
    ``w`` (W, L, 3) (midpoint rule), by a prefix scan of the steps."""
    n_win, n = w.shape[:2]
    x = qt.from_rotvec((0.5 * (w[:, 1:] + w[:, :-1]) * dt).reshape(-1, 3)).reshape(n_win, n - 1, 4)
    off = 1
    while off < n - 1:  # x[i] becomes step[0] ⊗ … ⊗ step[i] (earlier steps on the left)
        x[:, off:] = _qmul(x[:, :-off], x[:, off:])
        off *= 2
    out = np.empty((n_win, n, 4))
    out[:, 0] = (1.0, 0.0, 0.0, 0.0)
    out[:, 1:] = x
    return out


def _point_force(f: Array, w: Array, wd: Array, o: Array) -> Array:
    """``f + Γ o`` (…, 3)."""
    out: Array = f + np.cross(wd, o) + np.cross(w, np.cross(w, o))
    return out


def _windows(
    upper: SensorStream,
    lower: SensorStream,
    bias_upper: Array,
    bias_lower: Array,
    upper_matrix: Array,
    lower_time_offset_s: float,
    t_from: float,
    t_to: float,
    min_rate_rad_s: float,
    max_windows: int | None,
) -> _Windows | None:
    tu = np.asarray(upper.t, dtype=np.float64)
    i0, i1 = np.searchsorted(tu, [t_from, t_to])
    if i1 - i0 < 8 or len(lower) < 8:
        return None
    t = tu[i0:i1]
    fu = np.asarray(upper.acc[i0:i1], dtype=np.float64)
    wu = (np.asarray(upper.gyr[i0:i1], dtype=np.float64) - bias_upper) @ upper_matrix.T
    tl = np.asarray(lower.t, dtype=np.float64) - lower_time_offset_s
    nominal = float(np.median(np.diff(t)))
    if not nominal > 0.0:
        return None
    # The forearm at the upper instants, only between neighbours a sample apart.
    j = np.clip(np.searchsorted(tl, t), 1, len(tl) - 1)
    span = tl[j] - tl[j - 1]
    a = np.clip((t - tl[j - 1]) / np.where(span > 0, span, 1.0), 0.0, 1.0)[:, None]

    def at(x: Array) -> Array:
        x = np.asarray(x, dtype=np.float64)
        out: Array = (1.0 - a) * x[j - 1] + a * x[j]
        return out

    fl, gl = at(lower.acc), at(lower.gyr) - bias_lower
    finite = np.all(np.isfinite(np.hstack([fu, wu, fl, gl])), axis=1)
    finite &= (span < 1.5 * nominal) & (t >= tl[0]) & (t <= tl[-1])
    wud, near_u = rate_derivative(wu, t, finite, nominal)
    gld, _ = rate_derivative(gl, t, finite, nominal)
    n = max(2, round(WINDOW_S / nominal))
    # From the first sample past the smoothing edge of the start (or a bad sample there):
    # the live pre-roll holds two windows at most.
    good = np.flatnonzero(finite & ~near_u)
    starts = np.arange(int(good[0]) if good.size else 0, len(t) - n, n)
    if starts.size == 0:
        return None
    idx = starts[:, None] + np.arange(n + 1)[None, :]
    ok = np.all(finite[idx] & ~near_u[idx], axis=1)
    ok &= np.all(np.diff(t)[idx[:, :-1]] < 1.5 * nominal, axis=1)
    ok &= np.linalg.norm(np.where(finite[:, None], gl, 0.0), axis=1)[idx].mean(axis=1) >= (
        min_rate_rad_s
    )
    idx = idx[ok]
    if idx.shape[0] == 0:
        return None
    if max_windows is not None and len(idx) > max_windows:
        idx = idx[np.linspace(0, len(idx) - 1, max_windows).astype(np.int64)]
    fl_t, gl_t = np.gradient(fl, t, axis=0), np.gradient(gl, t, axis=0)
    return _Windows(fu[idx], wu[idx], wud[idx], fl[idx], gl[idx], gld[idx], fl_t[idx],
                    gl_t[idx], _turns(wu[idx], nominal), nominal)  # fmt: skip


def residuals(win: _Windows, x: Array, turns: Array | None = None) -> Array:
    """What is left of ``Q ΔU e_U − ΔL e_L`` (W, L, 3) m/s², ``Q`` fitted per window;
    ``turns``: ``ΔL`` when already known (it depends on ``M`` and ``δτ`` only)."""
    m = x[:9].reshape(3, 3)
    wl, wld = (win.gl + x[15] * win.gl_t) @ m.T, win.gld @ m.T
    eu = _point_force(win.fu, win.wu, win.wud, x[9:12])
    el = _point_force(win.fl + x[15] * win.fl_t, wl, wld, x[12:15])
    shape = eu.shape
    dl = _turns(wl, win.dt) if turns is None else turns
    a = qt.rotate(win.du.reshape(-1, 4), eu.reshape(-1, 3)).reshape(shape)
    b = qt.rotate(dl.reshape(-1, 4), el.reshape(-1, 3)).reshape(shape)
    # Kabsch: the rotation Q of each window with Q a ≈ b.
    u, _, vt = np.linalg.svd(np.swapaxes(b, 1, 2) @ a)  # Σ b aᵀ per window
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    out: Array = a @ np.swapaxes(u @ vt, 1, 2) - b
    return out


def _jacobian(win: _Windows, x: Array, r: Array) -> Array:
    """Forward differences; the points do not change the forearm's turns."""
    jac = np.empty((r.size, N_PARAMS))
    m = x[:9].reshape(3, 3)
    turns = _turns((win.gl + x[15] * win.gl_t) @ m.T, win.dt)
    for k in range(N_PARAMS):
        xp = x.copy()
        xp[k] += 1e-6
        known = turns if 9 <= k < 15 else None
        jac[:, k] = (residuals(win, xp, known).reshape(-1) - r) / 1e-6
    return jac


def fit_from_elbow(
    upper: SensorStream,
    lower: SensorStream,
    bias_upper_rad_s: Array,
    bias_lower_rad_s: Array,
    upper_matrix: Array,
    lower_time_offset_s: float,
    t_rest: tuple[float, float],
    t_from: float,
    t_to: float,
    *,
    min_rate_rad_s: float,
    blocks: int,
    iterations: int,
) -> ElbowFit:
    """Fit the forearm gyro's ``M`` and the elbow in both sensors' axes from the samples in
    ``[t_from, t_to)`` (upper sensor's time, s). ``upper_matrix`` (3, 3): the upper gyro's
    correction (the identity when it has none). ``t_rest``: a span of the still pose (s),
    whose windows give the equations' noise; the forearm's specific force there points
    from the sensor towards the elbow (the fit starts with the elbow 0.25 m that way)."""
    fixed = (upper, lower, np.asarray(bias_upper_rad_s), np.asarray(bias_lower_rad_s),
             np.asarray(upper_matrix, dtype=np.float64))  # fmt: skip
    tau = float(lower_time_offset_s)
    win = _windows(*fixed, tau, t_from, t_to, min_rate_rad_s, MAX_WINDOWS)
    n = 0 if win is None else len(win)
    nan3 = np.full((3, 3), np.nan)

    def refused(reason: str) -> ElbowFit:
        return ElbowFit(np.eye(3), nan3, np.zeros(3), np.zeros(3), n, reason=reason)

    still = _windows(*fixed, tau, t_rest[0], t_rest[1], 0.0, None)
    if still is None:
        return refused("no still pose to measure the noise")
    if win is None or n < MIN_WINDOWS:
        return refused(
            f"too little forearm rotation: {n} windows of {WINDOW_S:g} s (need {MIN_WINDOWS})"
        )
    rest = still.fl.reshape(-1, 3).mean(axis=0)
    x = np.concatenate(
        [np.eye(3).reshape(9), np.zeros(3), 0.25 * rest / np.linalg.norm(rest), [0.0]]
    )
    # The forearm's clock offset is fitted to first order and the forearm re-sampled at it:
    # the calibration's may be unknown (zero) or too coarse for this fit.
    for round_ in range(CLOCK_ROUNDS):
        if round_:
            tau += float(x[15])
            x[15] = 0.0
            win = _windows(*fixed, tau, t_from, t_to, min_rate_rad_s, MAX_WINDOWS)
            if win is None or len(win) < MIN_WINDOWS:
                return refused("too little forearm rotation at the fitted clock offset")
            n = len(win)
        r = residuals(win, x).reshape(-1)
        jac = _jacobian(win, x, r)
        for _ in range(iterations):
            step = np.linalg.lstsq(jac, -r, rcond=None)[0]
            x = x + step
            r = residuals(win, x).reshape(-1)
            if not np.all(np.isfinite(r)):
                return refused("the fit did not converge")
            jac = _jacobian(win, x, r)
            if np.max(np.abs(step[:9])) < 1e-7 and abs(step[15]) < 1e-5:
                break
        if abs(x[15]) < 1e-3:
            break
    std = block_jackknife_std(jac, r, n, blocks)[:9].reshape(3, 3)
    rms = float(np.sqrt(np.mean(r**2)))
    noise = float(np.sqrt(np.mean(residuals(still, x) ** 2)))
    fit = ElbowFit(x[:9].reshape(3, 3), std, x[9:12], x[12:15], n, rms, noise,
                   lower_time_offset_s=tau + float(x[15]))  # fmt: skip
    far = max(float(np.linalg.norm(x[9:12])), float(np.linalg.norm(x[12:15])))
    if not rms <= MAX_RESIDUAL_RATIO * noise:
        reason = (
            f"the two segments do not turn as one elbow joins them: the fit leaves "
            f"{rms:.3f} m/s² RMS, noise alone gives {noise:.3f}"
        )
    elif far > MAX_POINT_M:
        reason = f"the elbow came out {far:.2f} m from a sensor (at most {MAX_POINT_M:g} m)"
    else:
        return fit
    return dataclasses.replace(fit, reason=reason)
