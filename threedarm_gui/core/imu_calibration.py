"""Per-sensor calibration of the accelerometer and gyroscope errors from a recording of
still poses (no equipment): the method of Tedaldi, Pretto & Menegatti (ICRA 2014, "A robust
and easy to implement method for IMU calibration without external equipments").

The sensor is held still in many orientations (``N ≥ 9``, better 12 or more, e.g. the
poses of ``threedarm simulate --movement imu_poses``), turned by hand or by the arm in
between. Then:

1. **Still intervals**: stretches of at least ``min_still_s`` where the gyro differs from its
   mean over the stretch by less than ``gyro_tol_rad_s`` and the accelerometer's norm from its
   mean by less than ``acc_tol_m_s2`` (bias-robust: the gyro's own offset does not matter).
2. **Accelerometer**: ``a = S (a_raw − b_a)`` with ``S`` symmetric (6 parameters) and ``b_a``
   (3) such that every still mean has the norm ``g``. Without an outside reference only the
   shape is observable, not a rotation of the axes; the symmetric factor is the choice with
   the least rotation (the polar decomposition), so the corrected axes are the physical
   ones turned by at most the skew part of the axes' coupling (about 1° for ±2 %).
3. **Gyroscope**: ``ω = M (ω_raw − b_g)``, ``M`` a full 3×3 matrix (scale, cross-axis and its
   alignment to the corrected accelerometer axes), ``b_g`` the mean over the still
   intervals (for this recording only: the tracker re-estimates the gyro's offset in each
   session's still pose, since it changes at every power-on). ``M`` makes the gyro-integrated
   rotation between consecutive still intervals carry the first one's gravity direction onto
   the second's.

Applied before anything else (``apply``): the tracker then sees corrected readings; the
magnetometer is left as it is (its hard iron is fitted by the tracker).

Frames and units: sensor axes; accelerations m/s², rates rad/s, times s.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.samples import ImuSample, SensorStream

Array = NDArray[np.float64]

#: Gravity (m/s²) the still means are scaled to; the local value differs by up to 0.2 %,
#: which only scales every corrected acceleration alike.
GRAVITY_M_S2 = 9.81
#: Fewest still intervals the fits accept (9 accelerometer parameters).
MIN_POSES = 9
#: Fewest turns between poses (without a radio gap) the gyro fit accepts.
MIN_TURNS = 6
#: Length (s) of the still stretch at each end of a turn whose gravity the gyro fit uses.
EDGE_S = 0.25
#: A step this many times the nominal one is a gap.
GAP_FACTOR = 3.0
#: Largest RMS residual (m/s²) of the still means' norms after the accelerometer fit.
MAX_ACC_RESIDUAL_M_S2 = 0.05
#: Largest RMS residual (rad, gravity direction) of the gyro fit.
MAX_GYRO_RESIDUAL_RAD = math.radians(1.0)


class ImuCalibrationError(ValueError):
    """The recording does not allow a calibration (too few or too similar still poses)."""


@dataclass(frozen=True)
class ImuCalibration:
    """One sensor's corrections: ``acc = acc_matrix @ (acc_raw − acc_bias_m_s2)``,
    ``gyr = gyro_matrix @ gyr_raw`` (the offset is left to the session's still pose).

    ``poses``: still intervals used; ``acc_rms_m_s2``: RMS of ``‖acc‖ − g`` over them after
    the fit; ``gyro_rms_deg``: RMS angle between predicted and measured gravity directions.
    """

    acc_matrix: Array  # (3, 3)
    acc_bias_m_s2: Array  # (3,)
    gyro_matrix: Array  # (3, 3)
    poses: int
    acc_rms_m_s2: float
    gyro_rms_deg: float

    def apply(self, s: SensorStream) -> SensorStream:
        """``s`` with corrected accelerometer and gyroscope (magnetometer unchanged)."""
        acc = (np.asarray(s.acc, dtype=np.float64) - self.acc_bias_m_s2) @ self.acc_matrix.T
        gyr = np.asarray(s.gyr, dtype=np.float64) @ self.gyro_matrix.T
        return SensorStream(s.t, acc, gyr, s.mag, dict(s.extra))

    def apply_row(self, acc: Array, gyr: Array) -> tuple[Array, Array]:
        """One sample: corrected ``acc`` (3,) m/s² and ``gyr`` (3,) rad/s."""
        return self.acc_matrix @ (acc - self.acc_bias_m_s2), self.gyro_matrix @ gyr

    def apply_sample(self, sample: ImuSample) -> ImuSample:
        """One live sample corrected as :meth:`apply` corrects a stream."""
        acc, gyr = self.apply_row(np.asarray(sample.acc), np.asarray(sample.gyr))
        return replace(
            sample,
            acc=(float(acc[0]), float(acc[1]), float(acc[2])),
            gyr=(float(gyr[0]), float(gyr[1]), float(gyr[2])),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "acc_matrix": self.acc_matrix.round(8).tolist(),
            "acc_bias_m_s2": self.acc_bias_m_s2.round(8).tolist(),
            "gyro_matrix": self.gyro_matrix.round(8).tolist(),
            "poses": self.poses,
            "acc_rms_m_s2": round(self.acc_rms_m_s2, 6),
            "gyro_rms_deg": round(self.gyro_rms_deg, 4),
        }

    @staticmethod
    def from_json(d: dict[str, Any]) -> ImuCalibration:
        """Inverse of :meth:`to_json`; ``ValueError`` naming the bad key."""
        try:
            am = np.array(d["acc_matrix"], dtype=np.float64)
            ab = np.array(d["acc_bias_m_s2"], dtype=np.float64)
            gm = np.array(d["gyro_matrix"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"IMU calibration: missing or malformed key ({e})") from None
        if am.shape != (3, 3) or gm.shape != (3, 3) or ab.shape != (3,):
            raise ValueError("IMU calibration: matrices must be 3×3 and the bias 3 values")
        if not (np.isfinite(am).all() and np.isfinite(gm).all() and np.isfinite(ab).all()):
            raise ValueError("IMU calibration: values must be finite")
        for name, m in (("acc_matrix", am), ("gyro_matrix", gm)):
            # A correction far from the identity is not a sensor error but a wrong file.
            if np.abs(m - np.eye(3)).max() > 0.2:
                raise ValueError(f"IMU calibration: {name} is more than 20 % from the identity")
        try:  # the fit's figures: informative only, but a wrong type is still named
            poses = int(d.get("poses", 0))
            acc_rms = float(d.get("acc_rms_m_s2", math.nan))
            gyro_rms = float(d.get("gyro_rms_deg", math.nan))
        except (TypeError, ValueError):
            raise ValueError(
                "IMU calibration: poses / acc_rms_m_s2 / gyro_rms_deg must be numbers"
            ) from None
        return ImuCalibration(am, ab, gm, poses, acc_rms, gyro_rms)


@dataclass(frozen=True)
class StillInterval:
    """Samples ``[i0, i1)`` of the recording held still."""

    i0: int
    i1: int


def still_intervals(
    t: Array,
    acc: Array,
    gyr: Array,
    *,
    min_still_s: float = 1.0,
    gyro_tol_rad_s: float = math.radians(5.0),
    acc_tol_m_s2: float = 0.3,
    window_s: float = 0.25,
) -> list[StillInterval]:
    """Still stretches of ``t`` (N,) s, ``acc``/``gyr`` (N, 3): every ``window_s`` window in
    them has the gyro within ``gyro_tol_rad_s`` of its window mean, the accelerometer within
    ``acc_tol_m_s2`` of its window mean, and the window's mean rate within
    ``gyro_tol_rad_s`` of the gyro's offset (the median rate of the windows that pass the
    first two tests — most of a recording of poses is still); each stretch trimmed by one
    window at both ends. The offset test is what tells a steady turn (about the vertical,
    where the accelerometer does not change) from a still pose, without assuming the
    offset is small."""
    n = t.shape[0]
    if n < 3:
        return []
    dt = float(np.median(np.diff(t)))
    w = max(3, round(window_s / dt))
    if n < w:
        return []
    # Every window of w samples: (n - w + 1, 3, w) views, no copies.
    gw = np.lib.stride_tricks.sliding_window_view(gyr, w, axis=0)
    aw = np.lib.stride_tricks.sliding_window_view(acc, w, axis=0)
    g_mean = gw.mean(axis=2)
    g_dev = np.abs(gw - g_mean[:, :, None]).max(axis=(1, 2))
    a_dev = np.abs(aw - aw.mean(axis=2, keepdims=True)).max(axis=(1, 2))
    steady = (g_dev < gyro_tol_rad_s) & (a_dev < acc_tol_m_s2)  # NaN compares False
    if not steady.any():
        return []
    offset = np.median(g_mean[steady], axis=0)
    calm = steady & (np.linalg.norm(g_mean - offset, axis=1) < gyro_tol_rad_s)
    quiet = np.zeros(n, dtype=bool)
    for i0 in np.flatnonzero(calm):
        quiet[i0 : i0 + w] = True
    out: list[StillInterval] = []
    i = 0
    while i < n:
        if not quiet[i]:
            i += 1
            continue
        j = i
        while j < n and quiet[j]:
            j += 1
        a, b = i + w, j - w
        if b > a and t[b - 1] - t[a] >= min_still_s - 2 * window_s:
            out.append(StillInterval(a, b))
        i = j
    # Whole-stretch check: a slow drift is not a still pose.
    kept = []
    for iv in out:
        g = gyr[iv.i0 : iv.i1]
        if np.abs(g - g.mean(axis=0)).max() < 2.0 * gyro_tol_rad_s:
            kept.append(iv)
    return kept


def _sym(p: Array) -> Array:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def fit_accelerometer(means: Array) -> tuple[Array, Array, float]:
    """``S`` (3, 3) symmetric and ``b`` (3,) m/s² so that ``‖S (m − b)‖ = g`` for the still
    means ``m`` (K, 3); returns them and the RMS residual (m/s²)."""
    from scipy.optimize import least_squares  # imported here: it is slow to import

    def resid(p: Array) -> Array:
        c = (means - p[6:9]) @ _sym(p[:6]).T
        return np.asarray(np.linalg.norm(c, axis=1) - GRAVITY_M_S2)

    p0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    r = least_squares(resid, p0, method="lm", x_scale=np.r_[np.full(6, 0.01), np.full(3, 0.1)])
    return _sym(r.x[:6]), r.x[6:9].copy(), float(np.sqrt(np.mean(r.fun**2)))


def _transitions(
    t: Array, gyr: Array, intervals: list[StillInterval]
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The gyro samples between consecutive still intervals, padded to one length: rates
    (P, L, 3) rad/s and steps (P, L) s (padding: zero), and which of the P transitions are
    whole (no step longer than ``GAP_FACTOR`` nominal steps: the rate across a radio gap is
    unknown)."""
    spans = [(a.i1 - 1, b.i0) for a, b in itertools.pairwise(intervals)]
    length = max(j - i for i, j in spans)
    p = len(spans)
    rates = np.zeros((p, length, 3))
    steps = np.zeros((p, length))
    whole = np.ones(p, dtype=bool)
    nominal = float(np.median(np.diff(t)))
    for k, (i, j) in enumerate(spans):
        m = j - i
        # Midpoint rule between samples i..j.
        rates[k, :m] = 0.5 * (gyr[i:j] + gyr[i + 1 : j + 1])
        steps[k, :m] = np.diff(t[i : j + 1])
        whole[k] = bool(steps[k, :m].max() <= GAP_FACTOR * nominal)
    return rates, steps, whole


def _integrate(rates: Array, steps: Array) -> Array:
    """Rotations (P, 4) [w, x, y, z] from the start of each transition to its end (body
    rates, sensor frame), all transitions at once."""
    q = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (rates.shape[0], 1))
    for i in range(rates.shape[1]):
        rot = rates[:, i] * steps[:, i : i + 1]
        q = qt.multiply(q, qt.from_rotvec(rot))
    return q


def fit_gyroscope(
    t: Array, gyr: Array, intervals: list[StillInterval], before: Array, after: Array
) -> tuple[Array, float]:
    """``M`` (3, 3) so that the rates ``M ω`` (ω: offset removed) carry the gravity
    direction at the end of each still interval (``before``, K − 1 unit vectors, corrected
    accelerometer axes) onto the one at the start of the next (``after``); returns it and
    the RMS angle error (rad)."""
    rates, steps, whole = _transitions(t, gyr, intervals)
    if whole.sum() < MIN_TURNS:
        raise ImuCalibrationError(
            f"only {int(whole.sum())} turns between the poses without a gap in the data, at "
            f"least {MIN_TURNS} are needed"
        )
    rates, steps = rates[whole], steps[whole]
    u0, u1 = before[whole], after[whole]
    n_pairs = u0.shape[0]

    def predicted(ms: Array) -> Array:
        """Gravity after each turn (J, P, 3) for the matrices ``ms`` (J, 3, 3), all at once:
        gravity is fixed in the world, so seen from the sensor after the turn it is R⁻¹ u0."""
        r = np.einsum("jab,plb->jpla", ms, rates).reshape(-1, rates.shape[1], 3)
        q = _integrate(r, np.tile(steps, (ms.shape[0], 1)))
        return qt.rotate(qt.conjugate(q), np.tile(u0, (ms.shape[0], 1))).reshape(-1, n_pairs, 3)

    def resid(p: Array) -> Array:
        return np.asarray((predicted(p.reshape(1, 3, 3))[0] - u1).ravel())

    def jac(p: Array) -> Array:
        # Forward differences, the nine perturbed integrations in one pass.
        h = 1e-6
        ms = np.repeat(p.reshape(1, 3, 3), 10, axis=0)
        for j in range(9):
            ms[j + 1].flat[j] += h
        pred = predicted(ms).reshape(10, -1)
        return np.asarray(((pred[1:] - pred[0]) / h).T)

    from scipy.optimize import least_squares  # imported here: it is slow to import

    r = least_squares(resid, np.eye(3).ravel(), jac=jac, method="lm", x_scale=0.01)
    err = np.linalg.norm(r.fun.reshape(-1, 3), axis=1)
    return r.x.reshape(3, 3), float(np.sqrt(np.mean(err**2)))


def calibrate_imu(s: SensorStream) -> ImuCalibration:
    """The corrections of one sensor from a recording of still poses (see module doc);
    :class:`ImuCalibrationError` with the reason when the recording does not allow it."""
    t = np.asarray(s.t, dtype=np.float64)
    acc = np.asarray(s.acc, dtype=np.float64)
    gyr = np.asarray(s.gyr, dtype=np.float64)
    ok = np.isfinite(acc).all(axis=1) & np.isfinite(gyr).all(axis=1) & np.isfinite(t)
    t, acc, gyr = t[ok], acc[ok], gyr[ok]
    intervals = still_intervals(t, acc, gyr)
    if len(intervals) < MIN_POSES:
        raise ImuCalibrationError(
            f"{len(intervals)} still poses found, at least {MIN_POSES} are needed (hold each "
            "pose still for 2 s)"
        )
    means = np.array([acc[iv.i0 : iv.i1].mean(axis=0) for iv in intervals])
    dirs = means / np.linalg.norm(means, axis=1, keepdims=True)
    # The poses must span the sphere: with the directions in one plane (or near one axis)
    # a scale or offset along the normal is not observable. Directions spread evenly over
    # the sphere give singular values of about sqrt(K / 3) on every axis; refuse below 15 %.
    spread = np.linalg.svd(dirs - dirs.mean(axis=0), compute_uv=False)
    if spread[-1] < 0.15 * math.sqrt(len(intervals) / 3.0):
        raise ImuCalibrationError(
            "the poses are too alike (gravity seen in too few directions): turn the sensor "
            "to face every way, including upside down"
        )
    sm, ba, acc_rms = fit_accelerometer(means)
    if acc_rms > MAX_ACC_RESIDUAL_M_S2:
        raise ImuCalibrationError(
            f"the still poses do not fit one accelerometer model ({acc_rms:.3f} m/s² RMS): "
            "hold each pose really still"
        )
    bias = np.mean([gyr[iv.i0 : iv.i1].mean(axis=0) for iv in intervals], axis=0)
    # The gyro fit compares gravity where each turn starts and ends: the mean of the
    # interval's first and last EDGE_S (a hand or an arm held still still sways by tenths of
    # a degree over a pose, which the whole interval's mean would put into the turn).
    edge = max(3, round(EDGE_S / float(np.median(np.diff(t)))))
    ends = np.array([acc[iv.i1 - edge : iv.i1].mean(axis=0) for iv in intervals])
    starts = np.array([acc[iv.i0 : iv.i0 + edge].mean(axis=0) for iv in intervals])
    g_end, g_start = ((x - ba) @ sm.T for x in (ends, starts))
    g_end /= np.linalg.norm(g_end, axis=1, keepdims=True)
    g_start /= np.linalg.norm(g_start, axis=1, keepdims=True)
    gm, gyro_rms = fit_gyroscope(t, gyr - bias, intervals, g_end[:-1], g_start[1:])
    if gyro_rms > MAX_GYRO_RESIDUAL_RAD:
        raise ImuCalibrationError(
            f"the turns between the poses do not fit one gyroscope model "
            f"({math.degrees(gyro_rms):.2f}° RMS)"
        )
    return ImuCalibration(sm, ba, gm, len(intervals), acc_rms, math.degrees(gyro_rms))
