"""Phase detection of the calibration movement: still pose, swing, back to rest.

Mounting-invariant signals only (the sensors may be strapped on any way):

* the norm ``|ω − b|`` (rad/s) of the gyroscope less its bias ``b`` (the mean over the
  steadiest second of the recording: an MPU-9250 may read up to ±5 °/s at rest, more than
  the motion thresholds) and the deviation of the accelerometer norm from the
  local gravity ``||f| − g|`` (m/s²), smoothed over ``smooth_s``: motion starts where either
  exceeds its *on* threshold and extends, with hysteresis, to where both are below their *off*
  thresholds (so the start of a slow swing is found where it really begins);
* the change of the gravity direction in each sensor's frame, from the accelerometer while
  quiet and from the bias-corrected gyroscope (integrated from the still pose) while moving:
  that is the arm's angle from its hanging position, whatever the mounting.

The swing is the first motion that takes the arm at least ``swing_min_angle_deg`` away from
the still pose and ends with the arm quiet and back down; pauses at the top (quiet, but not
down) belong to the swing, small fidgets before it are not swings. The still pose is the quiet
interval just before the swing. Batch (:func:`detect_phases`) and live
(:class:`SwingPhaseTracker`) use the same thresholds (:class:`PhaseParams`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.line_filters import label_runs
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample
from threedarm_gui.core.swing_calibration.signals import (
    SENSORS,
    CalibrationError,
    CommonGrid,
    angle_between_vectors_deg,
    moving_average,
)

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

STANDARD_GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class PhaseParams:
    """Thresholds of the phase detection (shared by batch and live detection)."""

    gyro_on_rad_s: float = 0.35  # motion starts above this |ω| (20°/s)
    gyro_off_rad_s: float = 0.12  # …and lasts until |ω| is below this (7°/s)
    acc_on_m_s2: float = 1.5  # ||f| − g| above this starts motion
    acc_off_m_s2: float = 0.5
    smooth_s: float = 0.1  # moving-average window of |ω| and ||f| − g|
    min_motion_s: float = 0.1  # shorter bursts (a tap, a spike) are not movements
    min_still_s: float = 2.0  # the still pose must last at least this long
    swing_min_angle_deg: float = 15.0  # a movement reaching this far from the pose is the swing
    rest_tolerance_deg: float = 10.0  # "back down": gravity direction this close to the pose
    min_rest_after_s: float = 0.5  # quiet and down this long ends the swing
    still_max_spread_deg: float = 2.0  # live: a still pose whose gravity drifts more restarts


@dataclass(frozen=True)
class SwingPhases:
    """Times (s, session clock) of the phases found in a recording.

    ``still``: [t_still_start, t_still_end]; ``swing``: [t_swing_start, t_swing_end];
    back at rest: [t_swing_end, t_rest_end]. ``peak_angle_deg`` is the largest angle of the
    upper arm from its still-pose direction during the swing.
    """

    t_still_start: float
    t_still_end: float
    t_swing_start: float
    t_swing_end: float
    t_rest_end: float
    peak_angle_deg: float

    @property
    def still_duration_s(self) -> float:
        return self.t_still_end - self.t_still_start

    @property
    def swing_duration_s(self) -> float:
        return self.t_swing_end - self.t_swing_start


@dataclass(frozen=True)
class MotionSignals:
    """Mounting-invariant signals on the common grid (see module doc).

    ``gyro_norm[sensor]`` (N,) rad/s and ``acc_dev[sensor]`` (N,) m/s², both smoothed;
    ``gravity_m_s2[sensor]`` the local gravity seen by that accelerometer; ``moving`` (N,).
    """

    gyro_norm: dict[str, Array]
    acc_dev: dict[str, Array]
    gravity_m_s2: dict[str, float]
    moving: BoolArray


def rest_gyro_bias(gyr: Array, acc: Array, dt: float, window_s: float = 1.0) -> Array:
    """Gyro bias (3,) rad/s: the mean rate over the steadiest window of ``window_s``, the one
    with the least variance of the specific force plus g² × the variance of the rate (m²/s⁴).
    A steady slow turn has a steady rate but a turning gravity direction, so it is not taken
    for rest; the recording starts with a still pose, so some window is at rest."""
    n = max(2, min(len(gyr), round(window_s / dt)))

    def variance(x: Array) -> tuple[Array, Array]:
        """Summed moving variance (N,) and the moving mean (N, 3) of ``x``."""
        mean = moving_average(x, n)
        spread = moving_average(x**2, n)
        spread -= np.square(mean)  # in place: a whole-shift session has millions of rows
        out: Array = np.sum(spread, axis=1)
        return out, mean

    var_acc, _ = variance(acc)
    var_gyr, mean_gyr = variance(gyr)
    score = var_acc + STANDARD_GRAVITY_M_S2**2 * var_gyr
    half = n // 2
    inner = score[half : max(len(score) - half, half + 1)]
    k = half + int(np.argmin(inner)) if len(inner) else int(np.argmin(score))
    out: Array = mean_gyr[k].copy()
    return out


def motion_signals(grid: CommonGrid, p: PhaseParams) -> MotionSignals:
    """Smoothed |ω − b| and ||f| − g| per sensor and the hysteresis motion mask (N,)."""
    n_smooth = max(1, round(p.smooth_s / grid.dt))
    gyro_norm: dict[str, Array] = {}
    acc_dev: dict[str, Array] = {}
    gravity: dict[str, float] = {}
    score_off = np.zeros(len(grid.t))
    score_on = np.zeros(len(grid.t))
    for s in SENSORS:
        bias = rest_gyro_bias(grid.gyr[s], grid.acc[s], grid.dt)
        w = moving_average(np.linalg.norm(grid.gyr[s] - bias, axis=1), n_smooth)
        f_norm = np.linalg.norm(grid.acc[s], axis=1)
        quiet = w < p.gyro_off_rad_s
        # The accelerometer's own gravity reading (absorbs a scale error).
        g = float(np.median(f_norm[quiet])) if np.count_nonzero(quiet) > 10 else 9.81
        d = moving_average(np.abs(f_norm - g), n_smooth)
        gyro_norm[s], acc_dev[s], gravity[s] = w, d, g
        score_off = np.maximum(score_off, np.maximum(w / p.gyro_off_rad_s, d / p.acc_off_m_s2))
        score_on = np.maximum(score_on, np.maximum(w / p.gyro_on_rad_s, d / p.acc_on_m_s2))
    regions, count = label_runs(score_off >= 1.0)
    moving = np.zeros(len(grid.t), dtype=bool)
    min_len = max(1, round(p.min_motion_s / grid.dt))
    for k in range(1, count + 1):
        idx = np.flatnonzero(regions == k)
        if len(idx) >= min_len and np.any(score_on[idx] >= 1.0):
            moving[idx] = True
    return MotionSignals(gyro_norm, acc_dev, gravity, moving)


def integrate_gyro(gyr_rad_s: Array, dt: float) -> Array:
    """Orientation q_0k (N, 4) of the sensor at sample k relative to sample 0 from body rates.

    Midpoint rule with the exact exponential of each step: q_{k+1} = q_k ⊗ exp(½ ω̄ dt),
    normalised after each step; the loop is compiled (``quaternion_rows.integrate_rows``):
    in Python a minute at 100 Hz took 21 ms, and the aligned refinement integrates five.
    """
    from threedarm_gui.core.quaternion_rows import integrate_rows

    mid = 0.5 * (gyr_rad_s[1:] + gyr_rad_s[:-1])
    steps = qt.from_rotvec(mid * dt).reshape(-1, 4)
    out = np.empty((len(gyr_rad_s), 4))
    if len(out):
        integrate_rows(np.ascontiguousarray(steps), out)
    return out


def up_direction_track(gyr_rad_s: Array, dt: float, up0: Array) -> Array:
    """The up direction in the sensor frame (N, 3), starting from ``up0`` at sample 0.

    A world-fixed vector seen from a rotating frame: u_k = R(q_0k)ᵀ u_0.
    """
    q = integrate_gyro(gyr_rad_s, dt)
    out: Array = qt.rotate(qt.conjugate(q), np.broadcast_to(up0, (len(q), 3)))
    return out


def _unit(v: Array) -> Array:
    out: Array = v / np.linalg.norm(v)
    return out


def _segments(mask: BoolArray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of ``mask``."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _motion_onset(sig: MotionSignals, q0: int, q1: int) -> int:
    """Index where the swing really starts, walking back from the off-threshold crossing.

    The hysteresis ends the still pose where |ω| exceeds the off threshold, by which time a
    slow swing has already turned the arm a little; walk back to where every sensor's
    smoothed |ω| was at its still-pose level (90th percentile of the quiet run × 1.5).
    """
    levels = {s: 1.5 * float(np.percentile(w[q0:q1], 90)) for s, w in sig.gyro_norm.items()}
    k = q1 - 1
    while k > q0 and any(sig.gyro_norm[s][k] > levels[s] for s in levels):
        k -= 1
    return k


def detect_phases(grid: CommonGrid, p: PhaseParams | None = None) -> SwingPhases:
    """Find still pose, swing and return to rest; :class:`CalibrationError` if impossible."""
    p = p or PhaseParams()
    sig = motion_signals(grid, p)
    quiet_runs = _segments(~sig.moving)
    motion_runs = _segments(sig.moving)
    if not motion_runs:
        raise CalibrationError(_undetected_swing_message(grid, sig, p))
    min_rest = max(1, round(p.min_rest_after_s / grid.dt))
    longest_quiet_before = 0.0
    for m_start, _m_end in motion_runs:
        before = [q for q in quiet_runs if q[1] == m_start]
        if not before:
            continue  # the recording starts moving: no still pose to refer to
        q0, q1 = before[0]
        longest_quiet_before = max(longest_quiet_before, (q1 - q0) * grid.dt)
        up0 = _unit(grid.acc[UPPER][q0:q1].mean(axis=0))
        ref = {s: _unit(grid.acc[s][q0:q1].mean(axis=0)) for s in SENSORS}
        bias = grid.gyr[UPPER][q0:q1].mean(axis=0)
        # The first quiet run after this motion with the arm back down ends the candidate.
        end: tuple[int, int] | None = None
        for r0, r1 in quiet_runs:
            if r0 <= m_start or r1 - r0 < min_rest:
                continue
            down = all(
                float(angle_between_vectors_deg(_unit(grid.acc[s][r0:r1].mean(axis=0)), ref[s]))
                < p.rest_tolerance_deg
                for s in SENSORS
            )
            if down:
                end = (r0, r1)
                break
        stop = end[0] if end is not None else len(grid.t)
        ups = up_direction_track(grid.gyr[UPPER][q0:stop] - bias, grid.dt, up0)
        peak = float(np.max(angle_between_vectors_deg(ups, up0)))
        if peak < p.swing_min_angle_deg:
            continue  # a fidget, not the swing
        if end is None:
            raise CalibrationError(
                "the swing did not end with the arm back down and still: after the swing let "
                f"the arm hang still for at least {p.min_rest_after_s:g} s"
            )
        start = _motion_onset(sig, q0, q1)
        return SwingPhases(
            t_still_start=float(grid.t[q0]),
            t_still_end=float(grid.t[start]),
            t_swing_start=float(grid.t[start]),
            t_swing_end=float(grid.t[end[0]]),
            t_rest_end=float(grid.t[end[1] - 1]),
            peak_angle_deg=peak,
        )
    if longest_quiet_before <= 0.0:
        raise CalibrationError(
            "no still pose found: start with the arm hanging still at your side for "
            f"{p.min_still_s:g} s, then swing"
        )
    raise CalibrationError(_undetected_swing_message(grid, sig, p))


def _undetected_swing_message(grid: CommonGrid, sig: MotionSignals, p: PhaseParams) -> str:
    """Why no swing was found: too slow (the arm did rise, below the motion thresholds) or
    too small; from the upper sensor's gravity direction against its first second."""
    n0 = max(1, min(len(grid.t), round(1.0 / grid.dt)))
    up0 = _unit(grid.acc[UPPER][:n0].mean(axis=0))
    smooth = moving_average(grid.acc[UPPER], max(1, round(0.5 / grid.dt)))
    peak = float(np.max(angle_between_vectors_deg(smooth, up0)))
    rate = math.degrees(float(np.max(sig.gyro_norm[UPPER])))
    how = "swing the straight arm out to the side, up to about shoulder height, and back down"
    if peak >= p.swing_min_angle_deg:
        return (
            f"no swing found: the swing was too slow to detect (the arm rose {peak:.0f}° but "
            f"turned at most {rate:.0f}°/s): {how}, taking about two to four seconds"
        )
    if peak < 3.0 and rate < math.degrees(p.gyro_off_rad_s):
        return f"no swing found (the arm did not move after the still pose): {how}"
    return (
        f"no swing found: the swing was too small to detect (the arm moved at most {peak:.0f}° "
        f"from the still pose, at most {rate:.0f}°/s): {how}, taking about two to four seconds"
    )


# ----------------------------------------------------------------------------- live tracker

WAITING_STILL = "waiting_still"
STILL = "still"
MOVED = "moved"
SWINGING = "swinging"
DONE = "done"


@dataclass(frozen=True)
class PhaseStatus:
    """What the live tracker reports after each sample (for the GUI wizard).

    ``phase``: one of ``waiting_still`` (hold still, hanging down), ``still`` (still pose
    being collected, ``still_elapsed_s`` so far), ``moved`` (the still pose was disturbed: it
    restarts once quiet), ``swinging`` (``arm_angle_deg`` now, ``peak_angle_deg`` so far,
    ``plane_deviation_deg`` of the swing axis from the horizontal), ``done``.
    """

    phase: str
    t: float
    still_elapsed_s: float
    arm_angle_deg: float
    peak_angle_deg: float
    plane_deviation_deg: float
    message: str


#: Live rest test: a window whose score (Σ var f + g² Σ var ω, m²/s⁴; see
#: :func:`rest_gyro_bias`) is below this is at rest. 0.06 admits an accelerometer that
#: wavers by 0.1 m/s² per axis (0.6° of tilt) together with a rate that wavers by 0.5 °/s —
#: a person holding still, with an MPU-9250's noise 5–10 times smaller — and refuses a turn
#: of 10 °/s, whose gravity ramp alone scores 0.24 over one second.
REST_MAX_SCORE_M2_S4 = 0.06
REST_WINDOW_S = 1.0


@dataclass
class _SensorSmoother:
    """Causal moving averages of |ω − b| and |f| over ``n`` samples, and the gyro bias ``b``.

    ``b`` (rad/s) is the mean rate of the latest ``n_rest``-sample window found at rest
    (score below ``REST_MAX_SCORE_M2_S4``) while :attr:`learn_bias` is on: an MPU-9250 may
    read up to ±5 °/s at rest, which would otherwise keep the raw |ω| above the thresholds
    (the batch detection takes the steadiest window of the whole recording instead). Plain
    floats and running sums: this runs on every live sample in the GUI thread.
    """

    n: int
    n_rest: int = 100
    learn_bias: bool = True
    w: deque[tuple[float, float, float]] = field(default_factory=deque)
    f: deque[float] = field(default_factory=deque)
    rest: deque[tuple[float, ...]] = field(default_factory=deque)
    sums: list[float] = field(default_factory=lambda: [0.0] * 12)  # Σx, Σx² of ω and f
    since_check: int = 0
    checks: int = 0
    bias: Array = field(default_factory=lambda: np.zeros(3))
    last_acc: Array = field(default_factory=lambda: np.zeros(3))
    last_gyr: Array = field(default_factory=lambda: np.zeros(3))
    seen: bool = False

    def push(self, acc: Array, gyr: Array) -> None:
        gx, gy, gz = float(gyr[0]), float(gyr[1]), float(gyr[2])
        ax, ay, az = float(acc[0]), float(acc[1]), float(acc[2])
        self.w.append((gx, gy, gz))
        self.f.append(math.sqrt(ax * ax + ay * ay + az * az))
        if len(self.w) > self.n:
            self.w.popleft()
            self.f.popleft()
        if self.learn_bias:
            self._learn((gx, gy, gz, ax, ay, az))
        self.last_acc, self.last_gyr, self.seen = acc, gyr, True

    def _learn(self, x: tuple[float, ...]) -> None:
        sums, rest = self.sums, self.rest
        rest.append(x)
        for i, v in enumerate(x):
            sums[i] += v
            sums[6 + i] += v * v
        if len(rest) > self.n_rest:
            for i, v in enumerate(rest.popleft()):
                sums[i] -= v
                sums[6 + i] -= v * v
        self.since_check += 1
        # The rest test every tenth of a window is plenty; an exact re-sum once a window
        # keeps the running sums from drifting by rounding.
        if len(rest) < self.n_rest or self.since_check < max(1, self.n_rest // 10):
            return
        self.since_check = 0
        self.checks += 1
        if self.checks % 10 == 0:
            cols = list(zip(*rest, strict=True))
            sums[:6] = [math.fsum(c) for c in cols]
            sums[6:] = [math.fsum(v * v for v in c) for c in cols]
        m = len(rest)
        var = [max(0.0, sums[6 + i] / m - (sums[i] / m) ** 2) for i in range(6)]
        score = sum(var[3:]) + STANDARD_GRAVITY_M_S2**2 * sum(var[:3])
        if score < REST_MAX_SCORE_M2_S4:
            self.bias = np.array(sums[:3]) / m

    def gyro_norm(self) -> float:
        if not self.w:
            return 0.0
        bx, by, bz = float(self.bias[0]), float(self.bias[1]), float(self.bias[2])
        total = sum(math.sqrt((x - bx) ** 2 + (y - by) ** 2 + (z - bz) ** 2) for x, y, z in self.w)
        return total / len(self.w)

    def acc_dev(self, g: float) -> float:
        return sum(abs(v - g) for v in self.f) / len(self.f) if self.f else 0.0


def _angle3_deg(a: Array, b: Array) -> float:
    """Angle (deg) between two 3-vectors, as :func:`angle_between_vectors_deg` but in plain
    floats (the live tracker calls it on every sample)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return math.degrees(
        math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a0 * b0 + a1 * b1 + a2 * b2)
    )


class SwingPhaseTracker:
    """Live phase detection for the calibration wizard: feed samples, read :attr:`status`.

    Uses the thresholds of :class:`PhaseParams` causally: the still pose is accepted after
    ``min_still_s`` quiet seconds; motion before that (or a drift of the gravity direction by
    more than ``still_max_spread_deg``) reports ``moved`` and restarts it; a swing is done when
    the arm, having gone at least ``swing_min_angle_deg`` out, is quiet and down again for
    ``min_rest_after_s``. A movement that stays smaller returns to the still pose collection.
    """

    def __init__(self, params: PhaseParams | None = None, rate_hz: float = 100.0) -> None:
        self.params = params or PhaseParams()
        n = max(1, round(self.params.smooth_s * rate_hz))
        n_rest = max(2, round(REST_WINDOW_S * rate_hz))
        self._sm = {s: _SensorSmoother(n, n_rest) for s in SENSORS}
        self._phase = WAITING_STILL
        self._t = 0.0
        self._t_quiet_start: float | None = None
        self._acc_sum = {s: np.zeros(3) for s in SENSORS}
        self._gyr_sum = np.zeros(3)
        self._count = 0
        self._up0 = np.array([0.0, 0.0, 1.0])
        self._ref = {s: self._up0 for s in SENSORS}
        self._bias = np.zeros(3)
        self._q = qt.IDENTITY.copy()
        self._t_prev: float | None = None
        self._gyr_prev = np.zeros(3)
        self._angle = 0.0
        self._peak = 0.0
        self._scatter = np.zeros((3, 3))
        self._plane_dev = 0.0
        self._t_rest_start: float | None = None
        self._g = {s: STANDARD_GRAVITY_M_S2 for s in SENSORS}
        self.phases_times: dict[str, float] = {}

    @property
    def phase(self) -> str:
        return self._phase

    @property
    def status(self) -> PhaseStatus:
        elapsed = 0.0
        if self._phase == STILL and self._t_quiet_start is not None:
            elapsed = self._t - self._t_quiet_start
        return PhaseStatus(
            self._phase,
            self._t,
            elapsed,
            self._angle,
            self._peak,
            self._plane_dev,
            self._message(elapsed),
        )

    def _message(self, elapsed: float) -> str:
        p = self.params
        if self._phase == WAITING_STILL:
            return "Let the arm hang straight down, palm facing the thigh, and hold still."
        if self._phase == STILL:
            if elapsed >= p.min_still_s:
                return "Still pose OK. Now swing the straight arm out to the side and back."
            return f"Hold still… {elapsed:.1f} of {p.min_still_s:g} s"
        if self._phase == MOVED:
            return "You moved during the still pose. Let the arm hang still to start again."
        if self._phase == SWINGING:
            return f"Swinging: arm at {self._angle:.0f}° (highest {self._peak:.0f}°)."
        return "Swing recorded. Keep the arm down while the calibration is computed."

    def push_many(self, samples: list[ImuSample]) -> PhaseStatus:
        for s in samples:
            self.push(s)
        return self.status

    def push(self, sample: ImuSample) -> PhaseStatus:
        """Feed one sample (either sensor); the state advances on upper-sensor samples."""
        if sample.sensor not in self._sm:
            return self.status
        acc = np.asarray(sample.acc, dtype=np.float64)
        gyr = np.asarray(sample.gyr, dtype=np.float64)
        self._sm[sample.sensor].push(acc, gyr)
        if sample.sensor == UPPER and self._sm[LOWER].seen:
            self._step(sample.t, acc, gyr)
        return self.status

    def _scores(self) -> tuple[float, float]:
        p = self.params
        on = off = 0.0
        for s in SENSORS:
            w, d = self._sm[s].gyro_norm(), self._sm[s].acc_dev(self._g[s])
            off = max(off, w / p.gyro_off_rad_s, d / p.acc_off_m_s2)
            on = max(on, w / p.gyro_on_rad_s, d / p.acc_on_m_s2)
        return on, off

    def _start_still(self, t: float) -> None:
        self._phase = STILL
        self._t_quiet_start = t
        self._acc_sum = {s: np.zeros(3) for s in SENSORS}
        self._gyr_sum = np.zeros(3)
        self._count = 0

    def _step(self, t: float, acc: Array, gyr: Array) -> None:
        self._t = t
        on, off = self._scores()
        quiet = off < 1.0
        moving = on >= 1.0
        if self._phase in (WAITING_STILL, MOVED):
            if quiet:
                self._start_still(t)
        elif self._phase == STILL:
            self._still_step(t, gyr, moving)
        elif self._phase == SWINGING:
            self._swing_step(t, acc, gyr, quiet)
        self._t_prev, self._gyr_prev = t, gyr

    def _still_step(self, t: float, gyr: Array, moving: bool) -> None:
        p = self.params
        assert self._t_quiet_start is not None
        elapsed = t - self._t_quiet_start
        drift = 0.0
        if self._count > 20:
            mean_up = _unit(self._acc_sum[UPPER])
            drift = _angle3_deg(_unit(self._sm[UPPER].last_acc), mean_up)
        # Leaving the pose: quick motion, or a slow drift of the gravity direction.
        if moving or drift > 2.0 * p.still_max_spread_deg:
            if elapsed >= p.min_still_s:
                self._begin_swing(t)
            else:
                self._phase = MOVED
            return
        for s in SENSORS:
            self._acc_sum[s] += self._sm[s].last_acc
        self._gyr_sum += gyr
        self._count += 1

    def _begin_swing(self, t: float) -> None:
        self._phase = SWINGING
        self._up0 = _unit(self._acc_sum[UPPER])
        self._ref = {s: _unit(self._acc_sum[s]) for s in SENSORS}
        self._g = {s: float(np.linalg.norm(self._acc_sum[s])) / self._count for s in SENSORS}
        self._bias = self._gyr_sum / self._count
        for sm in self._sm.values():  # the swing is no rest: keep the still pose's bias
            sm.learn_bias = False
        self._sm[UPPER].bias = self._bias
        self._q = qt.IDENTITY.copy()
        self._peak = self._angle = 0.0
        self._scatter = np.zeros((3, 3))
        self._t_rest_start = None
        self.phases_times = {"t_still_start": float(self._t_quiet_start or t), "t_still_end": t}

    def _swing_step(self, t: float, acc: Array, gyr: Array, quiet: bool) -> None:
        p = self.params
        dt = t - (self._t_prev if self._t_prev is not None else t)
        w = 0.5 * (gyr + self._gyr_prev) - self._bias
        self._q = qt.normalize(qt.multiply(self._q, qt.from_rotvec(w * dt)))
        up = qt.rotate(qt.conjugate(self._q), self._up0)
        self._angle = float(_angle3_deg(up, self._up0))
        self._peak = max(self._peak, self._angle)
        self._scatter += np.outer(w, w)
        vals, vecs = np.linalg.eigh(self._scatter)
        if vals[-1] > 0.0:
            axis = vecs[:, -1]
            self._plane_dev = float(np.degrees(np.arcsin(min(1.0, abs(axis @ self._up0)))))
        down = all(
            float(_angle3_deg(_unit(self._sm[s].last_acc), self._ref[s])) < p.rest_tolerance_deg
            for s in SENSORS
        )
        if quiet and down:
            if self._t_rest_start is None:
                self._t_rest_start = t
            if t - self._t_rest_start >= p.min_rest_after_s:
                if self._peak >= p.swing_min_angle_deg:
                    self._phase = DONE
                    self.phases_times["t_swing_end"] = self._t_rest_start
                else:  # a small movement, not a swing: collect the still pose again
                    self._phase = MOVED
                    for sm in self._sm.values():
                        sm.learn_bias = True
        else:
            self._t_rest_start = None
