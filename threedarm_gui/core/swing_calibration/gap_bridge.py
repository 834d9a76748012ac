"""One sensor's radio gaps bridged while the elbow holds still, for a fit that integrates
both gyros from a pose (the aligned refinement's hinge fit; the swing's elbow-axis fit
integrates across gaps on interpolated rates, which cost it less than stopping there).

Over BLE a gap comes every few seconds, often in the calibration swing or the rest after it,
before any elbow motion. The gyros cannot be integrated across a gap, but while the arm keeps
its shape (elbow still: the swing, a rest) the relative orientation of the two sensors does
not change, so the missing sensor's rates are the other's turned by it. Whether the elbow held
still is checked by the relative rate on both sides of the gap, with the relative orientation
held across it: a turn of the elbow inside the gap shows as relative rate once the arm moves.
With a clock offset τ between the sensors, the held orientation keeps the lag τ·ω of that
moment.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.samples import LOWER, UPPER
from threedarm_gui.core.swing_calibration.joint_axis import (
    MIN_RELATIVE_RATE_RAD_S,
    relative_orientation,
)
from threedarm_gui.core.swing_calibration.signals import SENSORS, CommonGrid, moving_average

Array = NDArray[np.float64]


def bad_rows(grid: CommonGrid, k: int = 0) -> NDArray[np.bool_]:
    """Rows from ``k`` on in a gap or with a non-finite reading: the relative turn cannot
    be integrated across them."""
    bad: NDArray[np.bool_] = np.zeros(len(grid.t) - k, dtype=bool)
    for s in SENSORS:
        bad |= ~np.isfinite(grid.gyr[s][k:]).all(axis=1)
        bad |= ~np.isfinite(grid.acc[s][k:]).all(axis=1)
    if grid.in_gap is not None:
        bad |= grid.in_gap[k:]
    return bad


def sensor_bad_rows(grid: CommonGrid, sensor: str, k: int = 0) -> NDArray[np.bool_]:
    """Rows from ``k`` on where ``sensor`` alone is in a gap or has a non-finite reading
    (both sensors' gaps when the grid does not tell them apart)."""
    gap = grid.sensor_gap.get(sensor, grid.in_gap)
    bad = np.zeros(len(grid.t) - k, dtype=bool)
    bad |= ~np.isfinite(grid.gyr[sensor][k:]).all(axis=1)
    bad |= ~np.isfinite(grid.acc[sensor][k:]).all(axis=1)
    if gap is not None:
        bad |= gap[k:]
    return bad


#: One sensor's gap from the pose on is bridged when at most this long (s) and the elbow
#: is still (relative rate below ``MIN_RELATIVE_RATE_RAD_S``) over ``BRIDGE_CHECK_S`` before
#: and after it: a calibration swing or a rest keeps the arm's shape across it.
MAX_BRIDGE_S = 0.5
BRIDGE_CHECK_S = 0.3


def _relative_rate(w_u: Array, w_l: Array, q_ul0: Array, dt: float) -> tuple[Array, Array]:
    """(|ω_rel| (N,) rad/s of the smoothed rates, q_UL (N, 4)) from ``q_ul0`` on."""
    q = relative_orientation(w_u, w_l, dt, q_ul0)
    n = max(1, round(0.1 / dt))
    rel = qt.rotate(q, moving_average(w_l, n)) - moving_average(w_u, n)
    return np.linalg.norm(rel, axis=1), q


def bridge_still_elbow_gaps(
    grid: CommonGrid, a: int, k_stop: int, w_u: Array, w_l: Array, q_ul0: Array
) -> int:
    """The end (grid row) of the stretch from row ``a`` (in the pose, relative orientation
    ``q_ul0``) that can be integrated: the first row of a gap not bridged (``k_stop`` when
    none). ``w_u`` / ``w_l`` (k_stop − a, 3) the bias-corrected rates of rows ``a:k_stop``,
    changed in place: in a bridged gap the missing sensor's rows get the other's rates turned
    by the relative orientation (the arm held its shape). A gap is bridged when only one
    sensor is missing, for at most ``MAX_BRIDGE_S``, with the elbow still over
    ``BRIDGE_CHECK_S`` of both sensors' samples after it and as much of that before it as the
    stretch has; after the gap that is checked with the relative orientation held across it,
    so a turn of the elbow inside the gap shows as relative rate once the arm moves."""
    dt = grid.dt
    n = k_stop - a
    bad = {s: sensor_bad_rows(grid, s, a)[:n] for s in SENSORS}
    either = bad[UPPER] | bad[LOWER]
    nb = max(2, round(BRIDGE_CHECK_S / dt))
    pos, q, k = 0, np.asarray(q_ul0, dtype=np.float64), 0
    while True:
        hits = np.flatnonzero(either[k:])
        if hits.size == 0:
            return k_stop
        g0 = k + int(hits[0])
        after = np.flatnonzero(~either[g0:])
        g1 = g0 + int(after[0]) if after.size else n
        missing = [s for s in SENSORS if bad[s][g0:g1].any()]
        if (
            len(missing) != 1
            or (g1 - g0) * dt > MAX_BRIDGE_S
            or g1 + nb > n
            or either[g1 : g1 + nb].any()
        ):
            return a + g0
        # The elbow still before the gap, on as much of BRIDGE_CHECK_S as the stretch has
        # (a gap at its very start has only the check after it).
        rate, q_piece = _relative_rate(w_u[pos : g0 + 1], w_l[pos : g0 + 1], q, dt)
        q = q_piece[-1]
        if g0 > pos and float(rate[-nb:].max()) >= MIN_RELATIVE_RATE_RAD_S:
            return a + g0
        if missing[0] == LOWER:
            w_l[g0:g1] = qt.rotate(qt.conjugate(q), w_u[g0:g1])
        else:
            w_u[g0:g1] = qt.rotate(q, w_l[g0:g1])
        rate, q_piece = _relative_rate(w_u[g0 : g1 + nb], w_l[g0 : g1 + nb], q, dt)
        if float(rate[g1 - g0 :].max()) >= MIN_RELATIVE_RATE_RAD_S:
            return a + g0
        pos, k = g0, g1  # q: the relative orientation at g0, held across the gap
