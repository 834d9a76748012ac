"""Files only: each sensor outage smoothed with a backward run of the same EKF.

Live, a segment whose sensor is missing can only coast (its orientation held, its variance
growing with ``coast_noise``) and restart from the magnetometer and accelerometer after the
outage, settling over seconds. A file also has what came after. Around every outage this
module runs the tracker's own EKF backwards in time, from a few seconds after the outage
(where the forward run has settled) to the outage's first row, and blends the two runs on
the rows where the forward run coasted or was still re-acquiring, each segment weighted by
the inverse of the two runs' orientation variances: the two-filter smoother's combination.
Inside an outage both runs coast, from either end, with variances growing from either end,
so the blend goes from the estimate before the outage to the one after it in proportion to
time; after the outage the backward run has data behind it and the settling forward run
gives way to it. Every other row is the forward run's, unchanged. The rows keep the forward
run's ``STEP_*`` flags (inside an outage they are still coasting rows: estimated, not
measured).

Time reversal. Rigid-body kinematics run backwards is rigid-body kinematics: the rates
change sign and the specific force and the field do not (ω̇ and [ω]×² keep their sign, so
the lever-arm terms stay as they are). The backward run is therefore the forward kernel on
the rows in reverse order with the time line negated (still ascending), the gyro readings
negated, and the calibration's gyro biases negated (``ω = M (gyro − b)`` reversed is
``M (−gyro + b)``). It starts from the forward run's state a few seconds after the outage
(plus a short burn-in for the low-pass and rate memory), with the orientation variance of
the forward run's last normal step and the hard iron it ended with, held fixed.
"""

from __future__ import annotations

import math
import mmap

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import arm_ekf
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.ekf_layout import (
    STEP_COAST_L,
    STEP_COAST_U,
    STEP_REACQ_L,
    STEP_REACQ_U,
    Aux,
    Calib,
    Param,
    State,
)
from threedarm_gui.core.paired_streams import PairedStreams

Array = NDArray[np.float64]

#: The forward run's rows whose variances the smoothing reads.
UNCERTAIN = STEP_COAST_U | STEP_COAST_L | STEP_REACQ_U | STEP_REACQ_L

#: The backward run's state is taken from the forward run's as long after an outage's last
#: coasting row as the forward run marks a segment settling at most (``settle_max_s``); the
#: run starts this many s further on, and its first rows (low-pass and rate memory filling)
#: are not used.
BURN_IN_S = 0.5


def variance_table(n: int) -> NDArray[np.float32]:
    """An (n, 2) zero table for the forward run's variances, on an anonymous memory map: the
    system commits a page only when a row on it is written, so on a session without outages
    (no row written) it costs no memory. (From the heap, numpy's empty table of an 8-hour
    session had raised the peak memory by 8 MB with no row written.)"""
    itemsize = np.dtype(np.float32).itemsize
    buf = mmap.mmap(-1, max(1, 2 * n * itemsize))
    return np.frombuffer(buf, dtype=np.float32, count=2 * n).reshape(n, 2)


def outage_windows(t: Array, flags: NDArray[np.int64], after_s: float) -> list[tuple[int, int]]:
    """Row ranges ``(first, last)`` (inclusive) of the backward runs: from each outage's
    first coasting row to ``after_s + BURN_IN_S`` after its last, outages whose ranges meet
    merged; none where the range would start inside an outage (the session ends there)."""
    coast = (flags & (STEP_COAST_U | STEP_COAST_L)) != 0
    edges = np.diff(np.concatenate(([0], coast.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    n = t.shape[0]
    out: list[tuple[int, int]] = []
    for a, b in zip(starts, ends, strict=True):
        if a == 0:
            continue  # no sample of both sensors yet: nothing to smooth from
        last = min(n - 1, int(np.searchsorted(t, t[b - 1] + after_s + BURN_IN_S)))
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], last))
        else:
            out.append((int(a), last))
    return [(a, b) for a, b in out if not coast[b]]


def _backward_start(aux_end: Array) -> Array:
    """The auxiliary state a backward run starts from: the forward run's last one, with the
    coasting, re-acquisition and settling memories and the rate statistics cleared and no
    previous rate."""
    aux = aux_end.copy()
    aux[Aux.INIT] = 1.0
    aux[Aux.FLAGS] = 0.0
    # The rates' split between shoulder and elbow is learnt afresh from the rows it runs
    # over (the session's last rows are not the outage's neighbourhood).
    aux[Aux.RATE_STATS : Aux.RATE_STATS + 4] = 0.0
    for k in range(2):
        aux[Aux.PREV_OK + k] = 0.0
        aux[Aux.SINCE_GYRO + k] = 0.0
        aux[Aux.SINCE_COAST + k] = math.inf
        aux[Aux.COAST_LEN + k] = 0.0
        aux[Aux.HEADING_LOST + k] = 0.0
        aux[Aux.ACQ_T + k] = 0.0
        aux[Aux.SINCE_FIX + k] = -1.0
    return aux


def backward_kernel_vectors(
    calib: Array, params: Array, aux_end: Array
) -> tuple[Array, Array, Array]:
    """The calibration, parameter and starting auxiliary vectors of a backward run: the gyro
    biases negated, the forward run's hard iron held when it had one for both sensors,
    :func:`_backward_start`."""
    cal_b = calib.copy()
    for o in (Calib.BIAS_U, Calib.BIAS_L):
        cal_b[o : o + 3] = -cal_b[o : o + 3]
    par_b = params.copy()
    if aux_end[Aux.HI_VALID] > 0.5 and aux_end[Aux.HI_VALID + 1] > 0.5:
        par_b[Param.USE_HI] = 0.0
    return cal_b, par_b, _backward_start(aux_end)


def backward_run(
    ps: PairedStreams,
    first: int,
    last: int,
    x_last: Array,
    var_last: NDArray[np.float32],
    vectors: tuple[Array, Array, Array],
) -> tuple[Array, NDArray[np.float32]]:
    """The EKF run backwards over rows ``first`` … ``last`` (inclusive) of ``ps``, starting
    at ``last`` from the state ``x_last`` (N_STATE,) with each segment's variance
    ``var_last`` (2,) spread over its block; ``vectors``: :func:`backward_kernel_vectors`.
    Returns the segment orientations (n, N_OUT) and variances (n, 2) in session order."""
    cal_b, par_b, aux0 = vectors
    rows = slice(last, first - 1 if first > 0 else None, -1)
    n = last - first + 1
    x = np.array(x_last[: arm_ekf.N_STATE], dtype=np.float64)
    p = np.zeros((arm_ekf.N_STATE, arm_ekf.N_STATE))
    for k, o in enumerate((State.Q_U, State.Q_L)):
        for i in range(4):
            p[o + i, o + i] = float(var_last[k]) / 4.0
    out = np.empty((n, arm_ekf.N_OUT))
    var = np.empty((n, 2), dtype=np.float32)
    c = np.ascontiguousarray
    arm_ekf.ekf_run(
        x, p, aux0.copy(), c(-ps.t[rows]),
        c(ps.acc_u[rows]), c(-ps.gyr_u[rows]), c(ps.mag_u[rows]),
        c(ps.acc_l[rows]), c(-ps.gyr_l[rows]), c(ps.mag_l[rows]),
        cal_b, par_b, math.nan, out, np.zeros(n), var, -1,
    )  # fmt: skip
    return out[::-1], var[::-1]


def smooth_outages(
    ps: PairedStreams,
    states: Array,
    var: NDArray[np.float32],
    flags: NDArray[np.int64],
    calib: Array,
    params: Array,
    aux_end: Array,
) -> int:
    """Blend a backward run into ``states`` (N, N_OUT) in place around every outage (see the
    module doc); ``var`` (N, 2) the forward run's orientation variances (read on the rows
    where a segment coasted or re-acquired only), ``flags`` its
    ``STEP_*`` flags, ``calib`` / ``params`` its kernel vectors, ``aux_end`` its auxiliary
    state after the last row. Returns the number of backward runs."""
    windows = outage_windows(ps.t, flags, float(params[Param.SETTLE_MAX_S]))
    if not windows:
        return 0
    vectors = backward_kernel_vectors(calib, params, aux_end)
    # The forward run's variance where it is settled (its last normal step's), for the
    # backward runs' start: the forward run writes its variances on uncertain rows only.
    var_settled = np.asarray(aux_end[Aux.SETTLE_REF : Aux.SETTLE_REF + 2], dtype=np.float32)
    for first, last in windows:
        out, var_b = backward_run(ps, first, last, states[last], var_settled, vectors)
        f = flags[first : last + 1]
        for k, cols in enumerate((arm_ekf.OUT_Q_U, arm_ekf.OUT_Q_L)):
            pick = np.flatnonzero((f & ((STEP_COAST_U | STEP_REACQ_U) << k)) != 0)
            if not pick.size:
                continue
            vf = var[first + pick, k].astype(np.float64)
            vb = var_b[pick, k].astype(np.float64)
            w = vf / np.maximum(vf + vb, 1e-300)
            rows = first + pick
            states[rows, cols] = qt.slerp(states[rows, cols], out[pick, cols], w)
    return len(windows)
