"""Signal helpers of the swing calibration: a common time grid, smoothing, differentiation.

The two sensors have their own clocks, rates and packet losses (session format), while the
calibration compares them sample by sample, so both are put on one uniform grid first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.line_filters import correlate_rows, uniform_filter_rows
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream

Array = NDArray[np.float64]

#: Sensors the swing calibration needs, in the order they are reported.
SENSORS: tuple[str, str] = (UPPER, LOWER)


class CalibrationError(Exception):
    """The calibration cannot be done; the message says what the user should do."""


@dataclass(frozen=True)
class CommonGrid:
    """Both sensors linearly interpolated onto one uniform time grid.

    ``t`` (N,) s; ``dt`` s; ``acc[sensor]`` (N, 3) m/s², ``gyr[sensor]`` (N, 3) rad/s,
    ``mag[sensor]`` (N, 3) µT, all in that sensor's axes; ``in_gap`` (N,) True where either
    sensor had no sample for more than ``GAP_SAMPLES`` grid steps (the values there are
    interpolated across the hole: fits leave them out), ``sensor_gap[sensor]`` (N,) the same
    for each sensor alone (empty when not known).
    """

    t: Array
    dt: float
    acc: dict[str, Array]
    gyr: dict[str, Array]
    mag: dict[str, Array]
    in_gap: NDArray[np.bool_] | None = None
    sensor_gap: dict[str, NDArray[np.bool_]] = field(default_factory=dict)

    def usable(self, rows: slice) -> NDArray[np.bool_]:
        """True for the rows of ``rows`` not in a gap."""
        n = len(self.t[rows])
        if self.in_gap is None:
            return np.ones(n, dtype=bool)
        out: NDArray[np.bool_] = ~self.in_gap[rows]
        return out

    def index(self, t_s: float) -> int:
        """Grid index nearest to time ``t_s`` (clipped to the grid)."""
        i = round((t_s - float(self.t[0])) / self.dt)
        return min(max(i, 0), len(self.t) - 1)


#: A hole longer than this many grid steps between two samples of a sensor is a gap.
GAP_SAMPLES = 3


def _gap_mask(t_new: Array, t: Array, dt: float) -> NDArray[np.bool_]:
    """True where ``t_new`` falls between two samples of ``t`` more than GAP_SAMPLES·dt apart."""
    i = np.clip(np.searchsorted(t, t_new, side="right"), 1, len(t) - 1)
    out: NDArray[np.bool_] = (t[i] - t[i - 1]) > GAP_SAMPLES * dt
    return out


def _interp(t_new: Array, t: Array, x: Array) -> Array:
    out: Array = np.empty((t_new.shape[0], x.shape[1]))
    for k in range(x.shape[1]):  # column by column into the result (no stacked copy)
        out[:, k] = np.interp(t_new, t, x[:, k])
    return out


def resample_streams(streams: dict[str, SensorStream], *, with_mag: bool = True) -> CommonGrid:
    """Interpolate the upper and lower streams onto a grid at the upper sensor's median rate.

    ``with_mag`` False leaves the magnetometers out (``mag`` empty), for the callers that do
    not use them: on a whole-shift session that is hundreds of MB and as many interpolations.

    Raises :class:`CalibrationError` when a sensor is missing, has too few samples or the two
    recordings do not overlap.
    """
    for name in SENSORS:
        s = streams.get(name)
        if s is None:
            raise CalibrationError(f"the recording has no '{name}' sensor; both are needed")
        if len(s) < 10:
            raise CalibrationError(f"the '{name}' sensor has only {len(s)} samples")
    up, lo = streams[UPPER], streams[LOWER]
    dt = float(np.median(np.diff(up.t)))
    if not np.isfinite(dt) or dt <= 0.0:
        raise CalibrationError("the upper sensor's time stamps are not increasing")
    t0 = max(float(up.t[0]), float(lo.t[0]))
    t1 = min(float(up.t[-1]), float(lo.t[-1]))
    if t1 - t0 < 20 * dt:
        raise CalibrationError("the two sensors' recordings do not overlap in time")
    n = int(np.floor((t1 - t0) / dt)) + 1
    t = t0 + dt * np.arange(n, dtype=np.float64)
    acc = {k: _interp(t, streams[k].t, streams[k].acc) for k in SENSORS}
    gyr = {k: _interp(t, streams[k].t, streams[k].gyr) for k in SENSORS}
    mag = {k: _interp(t, streams[k].t, streams[k].mag) for k in SENSORS} if with_mag else {}
    own = {k: _gap_mask(t, streams[k].t, dt) for k in SENSORS}
    gap = own[UPPER] | own[LOWER]
    return CommonGrid(t=t, dt=dt, acc=acc, gyr=gyr, mag=mag, in_gap=gap, sensor_gap=own)


def odd_window(seconds: float, dt: float, minimum: int = 3) -> int:
    """Number of samples (odd, ≥ ``minimum``) covering about ``seconds`` at step ``dt``."""
    n = max(minimum, round(seconds / dt))
    return n if n % 2 == 1 else n + 1


def moving_average(x: Array, n: int) -> Array:
    """Centred moving average over ``n`` samples along axis 0 (edges use the nearest value)."""
    out: Array = uniform_filter_rows(x, n, mode="nearest")
    return out


def _savgol_rows(n: int, dt: float) -> tuple[Array, Array]:
    """Savitzky–Golay weights (cubic, ``n`` points): rows (n, n) giving, for each position
    of the window, the fitted value and its time derivative (per s) from the window's
    samples. The centre row is the filter of the interior; the others serve the edges."""
    k = np.arange(n, dtype=np.float64) - (n - 1) / 2
    v = np.vander(k, 4, increasing=True)  # (n, 4): 1, k, k², k³
    coef = np.linalg.pinv(v)  # (4, n): polynomial coefficients from the samples
    value = v @ coef
    dv = np.column_stack([np.zeros(n), np.ones(n), 2 * k, 3 * k**2]) @ coef / dt
    return value, dv


def smooth_and_derivative(x: Array, dt: float, window_s: float) -> tuple[Array, Array]:
    """Savitzky–Golay (cubic) smoothing of ``x`` (N, k) and its time derivative (units/s).

    The same window is used for both so that a signal and its derivative keep the same
    bandwidth when they are combined (ω and ω̇ in the rigid-body relation). The edges are
    the cubic fitted to the first and last window (``scipy.signal.savgol_filter``'s
    ``mode="interp"``, which it equals to rounding; computed here with numpy (``scipy.ndimage``'s
    correlation, bit for bit, in ``core.line_filters``), since importing ``scipy.signal`` costs
    every command a third of a second).
    """
    x = np.asarray(x, dtype=np.float64)
    n = odd_window(window_s, dt, minimum=5)
    n = min(n, x.shape[0] - (1 - x.shape[0] % 2))
    value, dv = _savgol_rows(n, dt)
    h = n // 2
    s = correlate_rows(x, value[h], mode="nearest")
    d = correlate_rows(x, dv[h], mode="nearest")
    if x.shape[0] >= n:  # the edges from the first and the last window's cubic
        s[:h], d[:h] = value[:h] @ x[:n], dv[:h] @ x[:n]
        s[-h:], d[-h:] = value[-h:] @ x[-n:], dv[-h:] @ x[-n:]
    return s, d


def angle_between_vectors_deg(a: Array, b: Array) -> Array:
    """Angle (deg) between vectors ``a`` and ``b`` (..., 3), robust near 0 and 180°."""
    c = np.linalg.norm(np.cross(a, b), axis=-1)
    d = np.sum(a * b, axis=-1)
    out: Array = np.degrees(np.arctan2(c, d))
    return out
