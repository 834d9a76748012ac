"""The tracking pipeline: two IMU streams in, elbow and wrist positions out.

One implementation, two drivers:

* :class:`ArmTracker` — the streaming path (live GUI, replay): ``push`` one sample at a time.
* :func:`process_session` — the batch path (``threedarm process``): whole arrays at once.

Both pair the sensors the same way (the forearm's time stamps first put on the upper
sensor's clock with the calibration's ``lower_time_offset_s``, :mod:`core.sensor_clock`;
output on the upper sensor's sample times, and on the
forearm's where the upper sensor has no sample within ``max_interp_s / 2`` — an outage of
the upper sensor, whose segment then coasts while the forearm is still measured; the forearm
sensor linearly interpolated to the upper times across at most ``max_interp_s``, held for
half of it at the ends, and missing — NaN — where its samples are further apart), skip the
same bad samples (:mod:`threedarm_gui.core.screening`: a bad upper sample becomes NaN, a bad
forearm sample is dropped before pairing), run the same compiled EKF step
(:func:`threedarm_gui.core.arm_ekf.ekf_step`, which coasts a segment whose sample is NaN and
splits a step over a gap) and the same kinematic chain, and a test checks that they agree
sample for sample. Two differences: live, when one sensor's samples arrive later than
``max_wait_s`` (of the other sensor's time) the streaming path stops waiting and treats them
as missing, where the batch path would still have them; in a file, the batch path smooths
each outage with a backward run of the same EKF (``TrackerConfig.smooth_outages``,
:mod:`threedarm_gui.core.outage_smoothing`), which changes only the rows where a segment
coasted or re-acquired.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import arm_ekf, outage_smoothing
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.ekf_layout import Aux, State
from threedarm_gui.core.interp_rows import interp_columns
from threedarm_gui.core.kinematics import (
    elbow_flexion_deg,
    joint_positions,
    shoulder_elevation_deg,
)
from threedarm_gui.core.paired_streams import PairedStreams
from threedarm_gui.core.row_blocks import row_blocks
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample, SensorStream
from threedarm_gui.core.screening import bad_samples, is_bad
from threedarm_gui.core.segment_lengths import (
    DEFAULT_LOWER_LENGTH_M,
    DEFAULT_UPPER_LENGTH_M,
    is_absurd_length,
)
from threedarm_gui.core.sensor_clock import sample_on_upper_clock, stream_on_upper_clock
from threedarm_gui.core.still_pose import align_from_still_pose

Array = NDArray[np.float64]

#: Live and batch: the constrained EKF and the same EKF without the elbow constraint.
STREAMING_FILTERS = ("ekf", "ekf-unconstrained")
#: Batch only: unconstrained per-sensor filters (``core.filters``) for comparison.
PER_SENSOR_FILTERS = ("3darm", "vqf", "complementary")
FILTERS = STREAMING_FILTERS + PER_SENSOR_FILTERS


@dataclass
class TrackerConfig:
    """What the tracker needs besides the samples.

    ``calibration`` None means the aligned mounting of thesis ch. 3: GB and the gyro biases
    come from the first ``still_s`` seconds, which must be a still pose with the arm down.
    ``filter``: ``ekf`` (constrained, default) or ``ekf-unconstrained`` (same filter without
    the elbow constraint), live and batch; or, batch only, a per-sensor filter of
    ``core.filters`` (``3darm``, ``vqf``, ``complementary``) applied to each sensor alone.
    ``rate_hz`` is the nominal upper-sensor rate, needed only for the
    optional low-pass (estimated from the still pose when None).
    """

    upper_length_m: float = DEFAULT_UPPER_LENGTH_M
    lower_length_m: float = DEFAULT_LOWER_LENGTH_M
    side: str = "right"
    filter: str = "ekf"
    calibration: BodyCalibration | None = None
    still_s: float = 10.0
    ekf: ArmEkfParams = field(default_factory=ArmEkfParams)
    rate_hz: float | None = None
    max_wait_s: float = 0.25
    #: The forearm sensor is interpolated across at most this much time (s), and held for
    #: half of it at the ends of its stream; elsewhere it is missing.
    max_interp_s: float = 0.06
    #: Batch only: smooth each outage with a backward run of the EKF
    #: (:mod:`threedarm_gui.core.outage_smoothing`); the streaming path has no future to
    #: run back from.
    smooth_outages: bool = True

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"unknown filter {self.filter!r}; choose one of {', '.join(FILTERS)}")
        for name in ("upper_length_m", "lower_length_m"):
            v = getattr(self, name)
            if is_absurd_length(v):
                raise ValueError(f"{name} = {v!r} m is not a plausible segment length")

        if not 0.0 < self.max_interp_s < self.max_wait_s:
            raise ValueError("max_interp_s must be positive and shorter than max_wait_s")

    def ekf_params(self) -> ArmEkfParams:
        p = self.ekf
        if self.filter == "ekf-unconstrained" and p.use_constraint:
            from dataclasses import replace

            p = replace(p, use_constraint=False)
        return p


@dataclass(frozen=True)
class ArmPose:
    """One output sample: joint positions (m, GB) and segment orientations (GB)."""

    t: float
    elbow: Array
    wrist: Array
    q_upper: Array
    q_lower: Array
    elbow_flexion_deg: float
    shoulder_elevation_deg: float
    #: The EKF's ``STEP_*`` flags for this sample (``core.ekf_layout``): coasting etc.
    step_flags: int = 0
    #: A bad sample was skipped at this output sample (upper) or since the previous (forearm).
    outlier: bool = False


@dataclass
class ProcessResult:
    """Batch output; arrays share the first dimension N (the paired time line: the upper
    sensor's samples, plus the forearm's where the upper sensor has none)."""

    t: Array  # (N,) s
    elbow: Array  # (N, 3) m
    wrist: Array  # (N, 3) m
    q_upper: Array  # (N, 4)
    q_lower: Array  # (N, 4)
    elbow_flexion_deg: Array  # (N,)
    shoulder_elevation_deg: Array  # (N,)
    calibration: BodyCalibration
    #: (N,) int, the EKF's ``STEP_*`` flags per sample; zeros for per-sensor filters.
    step_flags: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    #: (N,) bool, a bad sample was skipped (see :attr:`ArmPose.outlier`).
    outlier: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    #: Aligned mode, batch: the elbow refinement's JSON report (``report_json``), if it ran.
    heading_refinement: dict[str, Any] | None = None
    #: The gyro self-calibration's report (JSON-ready), when it ran.
    gyro_self_calibration: dict[str, Any] | None = None
    #: The accelerometer self-calibration's report (JSON-ready), when it ran.
    accel_self_calibration: dict[str, Any] | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])


# ------------------------------------------------------------------------ pairing


def upper_gap_rows(t_upper: Array, t_lower: Array, hold_s: float) -> NDArray[np.bool_]:
    """(M,) which forearm times ``t_lower`` get a row of their own: those after the first
    upper sample with no upper sample (good or bad) within ``hold_s`` — inside an outage of
    the upper sensor, or after its stream ended. There the forearm is still measured while
    the upper arm coasts."""
    n = t_upper.shape[0]
    if n == 0 or t_lower.shape[0] == 0:
        return np.zeros(t_lower.shape[0], dtype=bool)
    i = np.searchsorted(t_upper, t_lower, side="left")  # first upper at or after each
    prev = t_upper[np.maximum(i - 1, 0)]
    nxt = t_upper[np.minimum(i, n - 1)]
    own: NDArray[np.bool_] = (
        (i > 0) & (t_lower - prev > hold_s) & ((i == n) | (nxt - t_lower > hold_s))
    )
    return own


#: Pairings of at least this many rows interpolate with the compiled :func:`interp_columns`.
INTERP_KERNEL_MIN_ROWS = 1 << 16


def pair_streams(
    upper: SensorStream, lower: SensorStream, max_interp_s: float = 0.06
) -> PairedStreams:
    """Both sensors on one time line: the upper sensor's sample times, plus the forearm's
    good sample times where the upper sensor has none (:func:`upper_gap_rows` with
    ``max_interp_s / 2``; the upper readings are NaN there). The forearm's good samples are
    interpolated linearly at the upper sample times where they are at most ``max_interp_s``
    apart (or one is at the same time), held for ``max_interp_s / 2`` at the ends, NaN
    elsewhere; bad upper samples are set to NaN."""
    bad_u = bad_samples(upper.acc, upper.gyr, upper.mag)
    bad_l = bad_samples(lower.acc, lower.gyr, lower.mag)
    good = ~bad_l
    lt = lower.t[good]
    hold = 0.5 * max_interp_s
    own = lt[upper_gap_rows(upper.t, lt, hold)]
    t = np.concatenate([upper.t, own])
    order = np.argsort(t, kind="stable")
    t = t[order]
    is_upper = order < upper.t.shape[0]

    # Built in place, one (N, 3) array per reading (an 8-hour session has millions of
    # rows: no NaN-masked copy of the input, no stacked temporaries).
    if is_upper.all():  # no rows of the forearm's own: the upper rows in time order
        from_upper = order
        nan_upper = bad_u[order]
    else:
        from_upper = order[is_upper]
        nan_upper = np.ones(t.shape[0], dtype=bool)
        nan_upper[is_upper] = bad_u[from_upper]

    # The usual case: no rows of the forearm's own and the upper times in order already.
    in_order = from_upper is order and bool(np.all(order[1:] > order[:-1]))

    def upper_rows(a: Array) -> Array:
        a = np.asarray(a, dtype=np.float64)
        out = np.empty((t.shape[0], 3))
        if in_order:
            out[:] = a
        elif from_upper is order:
            np.take(a, order, axis=0, out=out)
        else:
            out[is_upper] = a[from_upper]
        out[nan_upper] = np.nan
        return out

    n = lt.shape[0]
    if n == 0:
        missing = np.ones(t.shape[0], dtype=bool)
        nan3 = np.full((t.shape[0], 3), np.nan)
        lows = [nan3, nan3.copy(), nan3.copy()]
    else:
        b = np.searchsorted(lt, t, side="left")  # first good forearm sample at or after t
        bc = np.minimum(b, n - 1)
        ok = (b < n) & (lt[bc] == t)
        inner = (b > 0) & (b < n)
        ok |= inner & (lt[bc] - lt[np.maximum(b - 1, 0)] <= max_interp_s)
        ok |= (b == 0) & (lt[0] - t <= hold)
        ok |= (b == n) & (t - lt[-1] <= hold)
        missing = ~ok

        all_good = bool(good.all())
        # Long sessions: one compiled pass per reading instead of three ``np.interp``
        # searches (bit-identical); short ones do not load another kernel.
        compiled = t.shape[0] >= INTERP_KERNEL_MIN_ROWS
        good_rows = np.flatnonzero(good) if compiled else None

        def interp(a: Array) -> Array:
            out = np.empty((t.shape[0], 3))
            if good_rows is not None:
                fp = np.ascontiguousarray(a, dtype=np.float64)
                interp_columns(t, lt, b, fp, good_rows, out)
            else:
                for j in range(3):
                    out[:, j] = np.interp(t, lt, a[:, j] if all_good else a[good, j])
            out[missing] = np.nan
            return out

        lows = [interp(lower.acc), interp(lower.gyr), interp(lower.mag)]
    # A dropped forearm sample counts at the first output row at or after it.
    outlier = np.zeros(t.shape[0], dtype=bool)
    outlier[is_upper] = bad_u[from_upper]
    if bad_l.any() and t.shape[0]:
        rows = np.searchsorted(t, lower.t[bad_l], side="left")
        outlier[rows[rows < t.shape[0]]] = True
    return PairedStreams(
        t,
        upper_rows(upper.acc),
        upper_rows(upper.gyr),
        upper_rows(upper.mag),
        lows[0],
        lows[1],
        lows[2],
        outlier,
    )


_NAN3 = (math.nan, math.nan, math.nan)
LowerRow = tuple[Array, Array, Array]


def _values(s: ImuSample) -> LowerRow:
    return np.array(s.acc), np.array(s.gyr), np.array(s.mag)


def _missing() -> LowerRow:
    return np.array(_NAN3), np.array(_NAN3), np.array(_NAN3)


def _interp_sample(t: float, a: ImuSample, b: ImuSample) -> LowerRow:
    # The same slope form as np.interp, so live and batch agree to rounding.
    if b.t == a.t or t <= a.t:
        return _values(a)
    if t >= b.t:
        return _values(b)
    u = t - a.t
    d = b.t - a.t
    out = []
    for va, vb in ((a.acc, b.acc), (a.gyr, b.gyr), (a.mag, b.mag)):
        out.append(np.array([(vb[j] - va[j]) / d * u + va[j] for j in range(3)]))
    return out[0], out[1], out[2]


def nan_sample(s: ImuSample) -> ImuSample:
    """``s`` with all readings NaN (a bad upper sample keeps its row, the EKF coasts)."""
    return ImuSample(s.t, s.sensor, _NAN3, _NAN3, _NAN3, s.extra)


def _gap_upper(lower: ImuSample) -> ImuSample:
    """The missing upper sample of a row at forearm sample ``lower``'s time (all NaN)."""
    return ImuSample(lower.t, UPPER, _NAN3, _NAN3, _NAN3, {})


class StreamPairer:
    """Streaming counterpart of :func:`pair_streams`: emits (upper, lower-at-t, outlier)
    rows in time order. Screens the samples itself (bad upper samples become NaN, bad
    forearm ones are dropped and reported at the next row). A forearm sample with no upper
    sample within ``max_interp_s / 2`` becomes a row of its own with a NaN upper sample,
    once an upper sample after it has arrived or ``max_wait_s`` of forearm time has passed
    without one (:func:`upper_gap_rows`)."""

    def __init__(self, max_wait_s: float, max_interp_s: float = 0.06) -> None:
        # Rows in time order: an upper sample (waiting for the forearm) or a forearm sample
        # in an upper gap (ready), with the upper sample's bad flag.
        self._pending: deque[tuple[ImuSample, bool, ImuSample | None]] = deque()
        self._lower: deque[ImuSample] = deque()
        self._evicted: ImuSample | None = None  # the newest good sample dropped from _lower
        self._bad_lower: deque[float] = deque()
        # Forearm samples more than the hold after the newest upper sample: rows of their
        # own unless an upper sample comes within the hold after them.
        self._orphans: deque[ImuSample] = deque()
        self._last_upper_t: float | None = None
        self._max_wait_s = max_wait_s
        self._max_interp_s = max_interp_s

    def push(self, s: ImuSample) -> list[tuple[ImuSample, LowerRow, bool]]:
        bad = is_bad(s.acc, s.gyr, s.mag)
        hold = 0.5 * self._max_interp_s
        if s.sensor == UPPER:
            later: deque[ImuSample] = deque()
            for o in self._orphans:
                if s.t - o.t > hold:
                    self._pending.append((_gap_upper(o), False, o))
                elif o.t - s.t > hold:  # arrived before an older upper sample (live only)
                    later.append(o)
            self._orphans = later
            self._last_upper_t = s.t
            self._pending.append((nan_sample(s) if bad else s, bad, None))
        elif s.sensor == LOWER:
            if bad:
                self._bad_lower.append(s.t)
            else:
                self._lower.append(s)
                while len(self._lower) > 64:
                    self._evicted = self._lower.popleft()
                if self._last_upper_t is not None and s.t - self._last_upper_t > hold:
                    self._orphans.append(s)
                # Given up waiting for the upper sensor: its next sample would come more
                # than max_wait_s > hold after these.
                while self._orphans and s.t - self._orphans[0].t > self._max_wait_s:
                    o = self._orphans.popleft()
                    self._pending.append((_gap_upper(o), False, o))
        else:
            return []
        out = []
        while self._pending:
            u, bad_u, own = self._pending[0]
            row = _values(own) if own is not None else self._lower_at(u.t, final=False)
            if row is None:
                if self._pending[-1][0].t - u.t > self._max_wait_s:
                    # Given up waiting: a forearm sample after u would be more than
                    # max_wait_s > max_interp_s from the last one, so u is in a gap.
                    row = self._lower_at(u.t, final=True, end=False)
                else:
                    break
            assert row is not None
            self._pending.popleft()
            out.append((u, row, self._outlier(u.t, bad_u)))
        return out

    def flush(self) -> list[tuple[ImuSample, LowerRow, bool]]:
        # The upper stream has ended: forearm samples after it are rows of their own.
        for o in self._orphans:
            self._pending.append((_gap_upper(o), False, o))
        self._orphans.clear()
        out = []
        while self._pending and (self._lower or self._evicted is not None):
            u, bad_u, own = self._pending.popleft()
            row = _values(own) if own is not None else self._lower_at(u.t, final=True)
            assert row is not None
            out.append((u, row, self._outlier(u.t, bad_u)))
        return out

    def _outlier(self, t: float, bad_u: bool) -> bool:
        hit = bad_u
        while self._bad_lower and self._bad_lower[0] <= t:
            self._bad_lower.popleft()
            hit = True
        return hit

    def _lower_at(self, t: float, final: bool, end: bool = True) -> LowerRow | None:
        """The forearm at ``t``; None: wait for more. ``final``: do not wait, the stream
        has ended (``end``, the last sample is held briefly) or is in a gap."""
        low = self._lower
        hold = 0.5 * self._max_interp_s
        last = low[-1] if low else self._evicted
        if last is None:
            return _missing() if final else None
        if last.t < t:
            if not final:
                return None
            return _values(last) if end and t - last.t <= hold else _missing()
        # First good sample b at or after t, and the one before it (a).
        a = self._evicted
        for b in low:
            if b.t >= t:
                if b.t == t:
                    return _values(b)
                if a is None:
                    return _values(b) if b.t - t <= hold else _missing()
                if b.t - a.t <= self._max_interp_s:
                    return _interp_sample(t, a, b)
                return _missing()
            a = b
        raise AssertionError("unreachable")


# ------------------------------------------------------------------------ the filter


class _EkfRunner:
    """Owns the EKF state arrays; used by both the streaming and the batch path."""

    def __init__(self, calibration: BodyCalibration, params: ArmEkfParams, rate_hz: float) -> None:
        self.calib_vec = arm_ekf.calibration_vector(calibration)
        self.params_vec = params.vector(rate_hz)
        self.x = np.zeros(arm_ekf.N_STATE)
        for o in (State.Q_U, State.Q_L):
            self.x[o] = 1.0  # the start pose until both sensors have a valid sample
        self.p = np.zeros((arm_ekf.N_STATE, arm_ekf.N_STATE))
        self.aux = np.zeros(arm_ekf.N_AUX_TOTAL)
        self.t_prev = math.nan

    def step(self, t: float, u: LowerRow, lo: LowerRow) -> int:
        """One sample of each sensor (NaN: missing); returns the step's ``STEP_*`` flags."""
        dt = t - self.t_prev if not math.isnan(self.t_prev) else 0.0
        arm_ekf.ekf_step(
            self.x, self.p, self.aux, dt, u[0], u[1], u[2], lo[0], lo[1], lo[2],
            self.calib_vec, self.params_vec,
        )  # fmt: skip
        self.t_prev = t
        return int(self.aux[Aux.FLAGS])

    def recalibrate(self, old: BodyCalibration, new: BodyCalibration) -> None:
        """Switch to ``new`` mid-stream without losing the filter's state.

        The sensors have not moved, only our description of them: with ``D = q_enu_gb'* ⊗
        q_enu_gb`` (old GB coordinates to new) and ``C_k = s2s_old ⊗ s2s_new*`` each segment
        state becomes ``D ⊗ q_k ⊗ C_k`` and the covariance ``M P Mᵀ`` for that linear map; the
        hard-iron fit (sensor axes) is kept and the magnetic references are re-derived.
        """
        if self.aux[Aux.INIT] < 0.5:
            self.calib_vec = arm_ekf.calibration_vector(new)
            return
        d = qt.multiply(qt.conjugate(new.q_enu_gb), old.q_enu_gb)
        m = np.eye(arm_ekf.N_STATE)
        pairs = (
            (old.upper_sensor_to_segment, new.upper_sensor_to_segment),
            (old.lower_sensor_to_segment, new.lower_sensor_to_segment),
        )
        for k, (s_old, s_new) in enumerate(pairs):
            c = qt.multiply(s_old, qt.conjugate(s_new))
            # Columns of the map q ↦ D ⊗ q ⊗ C, applied to the basis quaternions.
            block = np.column_stack([qt.multiply(qt.multiply(d, e), c) for e in np.eye(4)])
            s = (State.Q_U, State.Q_L)[k]
            m[s : s + 4, s : s + 4] = block
            # The previous segment-frame gyro reading (for ω̇) moves into the new segment frame.
            o = Aux.PREV_W + 3 * k
            self.aux[o : o + 3] = qt.rotate(qt.conjugate(c), self.aux[o : o + 3])
        self.x[:] = m @ self.x
        self.p[:, :] = m @ self.p @ m.T
        self.calib_vec = arm_ekf.calibration_vector(new)
        arm_ekf.rederive_magnetic_references(self.aux, self.calib_vec)

    def run(
        self, ps: PairedStreams, smooth_outages: bool = False
    ) -> tuple[Array, NDArray[np.int64]]:
        """All rows: segment orientations (N, N_OUT) and ``STEP_*`` flags (N,);
        ``smooth_outages``: blend in a backward run around each outage
        (:func:`~threedarm_gui.core.outage_smoothing.smooth_outages`)."""
        n = ps.t.shape[0]
        out = np.empty((n, arm_ekf.N_OUT))
        flags = np.zeros(n)
        if smooth_outages:
            var = outage_smoothing.variance_table(n)
        else:
            var = np.empty((0, 2), dtype=np.float32)
        c = np.ascontiguousarray
        arm_ekf.ekf_run(
            self.x, self.p, self.aux, c(ps.t), c(ps.acc_u), c(ps.gyr_u), c(ps.mag_u),
            c(ps.acc_l), c(ps.gyr_l), c(ps.mag_l), self.calib_vec, self.params_vec,
            self.t_prev, out, flags, var, outage_smoothing.UNCERTAIN,
        )  # fmt: skip
        if n:
            self.t_prev = float(ps.t[-1])
        iflags = flags.astype(np.int64)
        if smooth_outages:
            outage_smoothing.smooth_outages(
                ps, out, var, iflags, self.calib_vec, self.params_vec, self.aux
            )
        return out, iflags


def _rate_from(t: Array) -> float:
    dt = np.diff(t)
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if dt.size else 100.0


def _check_streams(streams: dict[str, SensorStream]) -> None:
    for name in (UPPER, LOWER):
        if name not in streams or len(streams[name]) == 0:
            raise ValueError(f"the session has no samples of the {name} sensor")


def process_session(
    streams: dict[str, SensorStream], config: TrackerConfig, *, release_inputs: bool = False
) -> ProcessResult:
    """Batch path: track a whole session (see module doc).

    ``release_inputs``: the caller hands ``streams`` over, and the dict is emptied once the
    samples are paired, so that a long session's readings are not held twice (as streams
    and paired) while the filter runs (8 hours at 100 Hz: 460 MB less at the peak)."""
    _check_streams(streams)
    upper, lower = streams[UPPER], streams[LOWER]
    calib = config.calibration
    if calib is None:
        calib = align_from_still_pose(
            streams,
            upper_length_m=config.upper_length_m,
            lower_length_m=config.lower_length_m,
            side=config.side,
            still_s=config.still_s,
        )
    rate = config.rate_hz or _rate_from(
        upper.t[: max(2, int(np.searchsorted(upper.t, upper.t[0] + 2.0)))]
    )
    lower = stream_on_upper_clock(lower, calib.lower_time_offset_s)
    paired = pair_streams(upper, lower, config.max_interp_s)
    if release_inputs:
        streams.clear()
        del upper, lower
    t, outlier = paired.t, paired.outlier
    if config.filter in PER_SENSOR_FILTERS:
        states = _per_sensor_states(_held(paired), calib, config, rate)
        flags = np.zeros(len(t), dtype=np.int64)
    else:
        states, flags = _EkfRunner(calib, config.ekf_params(), rate).run(
            paired, config.smooth_outages
        )
    del paired  # the paired readings (six (N, 3) arrays) are not needed any more
    # Contiguous (N, 4) each: the row loops of core.quaternion would copy the strided
    # columns of the state table again for every product and rotation.
    q_u = np.ascontiguousarray(states[:, arm_ekf.OUT_Q_U])
    q_l = np.ascontiguousarray(states[:, arm_ekf.OUT_Q_L])
    del states
    return _result(t, q_u, q_l, calib, flags, outlier)


def _held(ps: PairedStreams) -> PairedStreams:
    """NaN rows replaced by the last valid one (the first valid one at the start), for the
    per-sensor comparison filters, which take no missing samples."""

    def fill(a: Array) -> Array:
        ok = np.isfinite(a).all(axis=1)
        if not ok.any():
            return np.nan_to_num(a)
        idx = np.where(ok, np.arange(len(a)), 0)
        np.maximum.accumulate(idx, out=idx)
        idx[: int(np.argmax(ok))] = int(np.argmax(ok))
        return a[idx]

    return PairedStreams(
        ps.t, fill(ps.acc_u), fill(ps.gyr_u), fill(ps.mag_u),
        fill(ps.acc_l), fill(ps.gyr_l), fill(ps.mag_l), ps.outlier,
    )  # fmt: skip


def _per_sensor_states(
    ps: PairedStreams, calib: BodyCalibration, config: TrackerConfig, rate_hz: float
) -> Array:
    """Segment orientations (N, 8) from one unconstrained filter per sensor.

    Aligned mounting: each sensor's orientation relative to its own mean in the still pose
    (thesis eq. 3.5–3.6, with a Markley mean). Swing calibration: through the calibrated
    GB frame and sensor-to-segment rotations.
    """
    from threedarm_gui.core.filters import make_filter

    out = np.empty((ps.t.shape[0], arm_ekf.N_OUT))
    still = ps.t < ps.t[0] + config.still_s
    settled = still & (ps.t >= ps.t[0] + config.still_s / 2)
    sensors = (
        (ps.gyr_u, ps.acc_u, ps.mag_u, calib.gyro_bias_upper_rad_s, calib.upper_sensor_to_segment),
        (ps.gyr_l, ps.acc_l, ps.mag_l, calib.gyro_bias_lower_rad_s, calib.lower_sensor_to_segment),
    )
    for k, (gyr, acc, mag, bias, s2s) in enumerate(sensors):
        name = ("upper", "lower")[k]
        rate = (gyr - bias) @ calib.gyro_matrix(name).T
        if calib.accel_corrected(name):
            acc = (acc - calib.accel_bias(name)) @ calib.accel_matrix(name).T
        q_es = make_filter(config.filter, 1.0 / rate_hz, True).run(rate, acc, mag)
        if calib.method == "aligned" and config.calibration is None:
            ref = qt.average(q_es[settled] if settled.any() else q_es[still])
            q = qt.multiply(qt.conjugate(ref), q_es)
        else:
            q = qt.multiply(qt.multiply(qt.conjugate(calib.q_enu_gb), q_es), qt.conjugate(s2s))
        out[:, (arm_ekf.OUT_Q_U, arm_ekf.OUT_Q_L)[k]] = q
    return out


def _result(
    t: Array,
    q_u: Array,
    q_l: Array,
    calib: BodyCalibration,
    flags: NDArray[np.int64],
    outlier: NDArray[np.bool_],
) -> ProcessResult:
    """The kinematic chain of segment orientations ``q_u``, ``q_l`` (N, 4), row by row,
    computed in blocks of rows (the same values, short temporaries)."""
    n = t.shape[0]
    elbow, wrist = np.empty((n, 3)), np.empty((n, 3))
    flexion, elevation = np.empty(n), np.empty(n)
    for b in row_blocks(n):
        elbow[b], wrist[b] = joint_positions(
            q_u[b], q_l[b], calib.upper_length_m, calib.lower_length_m
        )
        flexion[b] = elbow_flexion_deg(q_u[b], q_l[b])
        elevation[b] = shoulder_elevation_deg(q_u[b])
    return ProcessResult(
        t=t,
        elbow=elbow,
        wrist=wrist,
        q_upper=q_u,
        q_lower=q_l,
        elbow_flexion_deg=flexion,
        shoulder_elevation_deg=elevation,
        calibration=calib,
        step_flags=flags,
        outlier=outlier,
    )


class ArmTracker:
    """Streaming path: feed samples of both sensors in arrival order, get poses back."""

    def __init__(self, config: TrackerConfig) -> None:
        if config.filter not in STREAMING_FILTERS:
            raise ValueError(
                f"filter {config.filter!r} runs on files only; live tracking uses "
                f"{' or '.join(STREAMING_FILTERS)}"
            )
        self.config = config
        self._pairer = StreamPairer(config.max_wait_s, config.max_interp_s)
        self._calibration = config.calibration
        self._runner: _EkfRunner | None = None
        self._still: dict[str, list[ImuSample]] = {UPPER: [], LOWER: []}
        self._rate_probe: list[float] = []
        if self._calibration is not None and not self._needs_rate():
            self._runner = self._make_runner(100.0)

    def _needs_rate(self) -> bool:
        return self.config.ekf.lowpass_hz is not None and self.config.rate_hz is None

    def _make_runner(self, rate: float) -> _EkfRunner:
        assert self._calibration is not None
        return _EkfRunner(self._calibration, self.config.ekf_params(), self.config.rate_hz or rate)

    @property
    def phase(self) -> str:
        """``still_pose`` while collecting the aligned still pose, then ``tracking``."""
        return "tracking" if self._runner is not None else "still_pose"

    @property
    def calibration(self) -> BodyCalibration | None:
        return self._calibration

    @property
    def constraint_value(self) -> float:
        """Last ``Y_U · Z_L`` before the constraint update (≈ elbow abduction in rad)."""
        return float(self._runner.aux[Aux.CONSTRAINT]) if self._runner else math.nan

    def update_calibration(self, calibration: BodyCalibration) -> None:
        """Use ``calibration`` from now on, keeping the live state (e.g. after the heading was
        refined from the elbow axis while tracking): the arm does not jump and the filter
        does not restart, where a new tracker would wait for a new still pose."""
        if self._runner is not None and self._calibration is not None:
            self._runner.recalibrate(self._calibration, calibration)
        self._calibration = calibration

    def push(self, sample: ImuSample) -> list[ArmPose]:
        """Add one sample; returns the poses that became computable (possibly none).

        A forearm sample is put on the upper sensor's clock with the calibration in use when
        it arrives (none is known while the aligned still pose is collected: its offset is 0).
        """
        if sample.sensor == LOWER and self._calibration is not None:
            sample = sample_on_upper_clock(sample, self._calibration.lower_time_offset_s)
        if self._runner is None:
            return self._collect(sample)
        return self._track(self._pairer.push(sample))

    def flush(self) -> list[ArmPose]:
        """At the end of a stream: emit what is still waiting for the forearm sensor."""
        if self._runner is None:
            return []
        return self._track(self._pairer.flush())

    def _collect(self, s: ImuSample) -> list[ArmPose]:
        if s.sensor not in self._still:
            return []
        self._still[s.sensor].append(s)
        if self._calibration is not None:  # only waiting for a rate estimate
            if (
                len(self._still[UPPER]) < 2
                or self._still[UPPER][-1].t - self._still[UPPER][0].t < 2.0
            ):
                return []
            up = self._still[UPPER]
            rate = _rate_from(np.array([x.t for x in up]))
            self._runner = self._make_runner(rate)
        else:
            up, lo = self._still[UPPER], self._still[LOWER]
            if not up or not lo:
                return []
            t0 = min(up[0].t, lo[0].t)
            end = t0 + self.config.still_s
            if up[-1].t < end or lo[-1].t < end:
                return []
            streams = {
                UPPER: SensorStream.from_samples([x for x in up if x.t < end]),
                LOWER: SensorStream.from_samples([x for x in lo if x.t < end]),
            }
            self._calibration = align_from_still_pose(
                streams,
                upper_length_m=self.config.upper_length_m,
                lower_length_m=self.config.lower_length_m,
                side=self.config.side,
                still_s=self.config.still_s,
            )
            ut = streams[UPPER].t
            rate = _rate_from(ut[: max(2, int(np.searchsorted(ut, ut[0] + 2.0)))])
            self._runner = self._make_runner(rate)
        buffered = sorted(self._still[UPPER] + self._still[LOWER], key=lambda x: x.t)
        self._still = {UPPER: [], LOWER: []}
        rows = []
        for b in buffered:
            rows += self._pairer.push(b)
        return self._track(rows)

    def _track(self, rows: list[tuple[ImuSample, LowerRow, bool]]) -> list[ArmPose]:
        runner = self._runner
        calib = self._calibration
        assert runner is not None and calib is not None
        poses = []
        for u, lo, outlier in rows:
            flags = runner.step(u.t, _values(u), lo)
            q_u = qt.normalize(runner.x[State.Q_U : State.Q_U + 4].copy())
            q_l = qt.normalize(runner.x[State.Q_L : State.Q_L + 4].copy())
            elbow, wrist = joint_positions(q_u, q_l, calib.upper_length_m, calib.lower_length_m)
            poses.append(
                ArmPose(
                    t=u.t,
                    elbow=elbow,
                    wrist=wrist,
                    q_upper=q_u,
                    q_lower=q_l,
                    elbow_flexion_deg=float(elbow_flexion_deg(q_u, q_l)),
                    shoulder_elevation_deg=float(shoulder_elevation_deg(q_u)),
                    step_flags=flags,
                    outlier=outlier,
                )
            )
        return poses
