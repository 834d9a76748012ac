"""Time delay of the magnetometer relative to the gyroscope, estimated from a recording.

Magnetometers are often sampled more slowly than the gyro and their samples held or
delivered late (the AK8963 of the MPU-9250 runs at 100 Hz behind a 1 kHz gyro), so the
field reaches the filter some milliseconds after the rotation that produced it. While
the sensor turns, a late field gives a heading error of about (turn rate × delay), with
the same sign for as long as the turn lasts. A whole recording shows the delay: a field
constant in the earth frame turns in the sensor frame exactly as the gyro says,
``dm/dt = −ω × m``, and that holds only with the two signals on one time base. The delay
is the one that makes it hold best (least squares over the turning samples); offline the
field can then be read that much later, which no causal filter can do.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.line_filters import uniform_filter_rows

Array = NDArray[np.float64]

#: Longest delay searched (s), either sign: far beyond any sensor's sampling or transport
#: delay, short against the seconds a heading correction takes.
MAX_DELAY_S = 0.1
#: Smoothing window (s) before differentiating the field: a few periods of a 100 Hz
#: magnetometer whose samples are held between updates.
SMOOTHING_S = 0.05
#: Turns slower than this carry no timing information (VQF's least rotation rate for
#: judging a new field, ``mag_new_min_gyr_dps``).
MIN_RATE_DPS = 20.0


def estimate_mag_delay(ts: float, gyr: Array, mag: Array) -> float:
    """Delay (s) of ``mag`` (N, 3) µT behind ``gyr`` (N, 3) rad/s, sampled every ``ts`` s.

    Time base: the filters' (``gyr[i]`` turns sample i−1 into sample i). Positive: the
    field arrives late. 0.0 when the recording has too few turning samples
    to tell, or non-finite samples everywhere.
    """
    n = len(gyr)
    lags = round(MAX_DELAY_S / ts)
    ok = np.all(np.isfinite(gyr), axis=1) & np.all(np.isfinite(mag), axis=1)
    turning = ok & (np.linalg.norm(np.nan_to_num(gyr), axis=1) > math.radians(MIN_RATE_DPS))
    turning[: lags + 1] = False
    turning[n - lags - 1 :] = False
    if n < 4 * lags + 4 or int(np.sum(turning)) < max(10, n // 100):
        return 0.0
    width = max(1, round(SMOOTHING_S / ts))
    g_ok = np.where(ok[:, None], gyr, 0.0)
    # The filters take gyr[i] as the rate from sample i-1 to i, so the rate at sample i
    # on their time base is the mean of gyr[i] and gyr[i+1].
    g_at = 0.5 * (g_ok + np.vstack([g_ok[1:], g_ok[-1:]]))
    g = uniform_filter_rows(g_at, width)
    m = uniform_filter_rows(np.where(ok[:, None], mag, 0.0), width)
    dm = np.gradient(m, ts, axis=0)
    cost = np.empty(2 * lags + 1)
    for j, lag in enumerate(range(-lags, lags + 1)):
        g_then = np.roll(g, lag, axis=0)  # g_then[i] = g[i - lag]: the rate `lag` samples earlier
        r = dm[turning] + np.cross(g_then[turning], m[turning])
        cost[j] = float(np.mean(np.sum(r * r, axis=1)))
    j = int(np.argmin(cost))
    frac = 0.0
    if 0 < j < len(cost) - 1:  # vertex of the parabola through the minimum and its neighbours
        c0, c1, c2 = cost[j - 1], cost[j], cost[j + 1]
        den = c0 - 2.0 * c1 + c2
        frac = 0.5 * (c0 - c2) / den if den > 0.0 else 0.0
    return (j - lags + frac) * ts


def advance(signal: Array, ts: float, delay_s: float) -> Array:
    """``signal`` (N, 3) read ``delay_s`` later: row i becomes the value at time i·ts + delay.

    Linear interpolation between samples; the ends are held.
    """
    n = len(signal)
    if n == 0 or delay_s == 0.0:
        return signal.copy()
    t = np.arange(n, dtype=np.float64)
    at = t + delay_s / ts
    out = np.empty_like(signal)
    for axis in range(signal.shape[1]):
        out[:, axis] = np.interp(at, t, signal[:, axis])
    return out
