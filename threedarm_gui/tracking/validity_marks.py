"""What the app marks as uncertain while it shows a tracked arm (no Qt: the UI only draws it).

Every pose row carries its validity code and the tracker's step flags
(``core.pose_layout.VALIDITY`` / ``STEP_FLAGS``). From the newest rows, and from how long
each sensor has been silent, ``live_marks`` says

* how each segment is to be drawn: ``Validity.OK`` (measured), ``REACQUIRING`` (data back,
  the heading waits for a magnetometer fix or the filter has not settled since) or
  ``COASTING`` (no data from its sensor: the segment is carried on by prediction alone,
  or — when the upper-arm sensor is silent and no pose comes at all — shown where it was
  last tracked);
* the status line, e.g. ``forearm sensor: no data for 1.4 s — forearm position estimated``;
* the uncertain stretches of the plots' time line (``uncertain_spans``).

A silent upper-arm sensor is seen from the sample counts, not from the poses: the tracker
emits one pose per upper-arm sample, so while that sensor is silent no pose comes at all.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core import pose_layout as col
from threedarm_gui.core.ekf_layout import (
    STEP_COAST_L,
    STEP_COAST_U,
    STEP_GAP,
    STEP_NOT_INIT,
    STEP_REACQ_L,
    STEP_REACQ_U,
)
from threedarm_gui.core.validity import Validity
from threedarm_gui.tracking.gap_breaks import GAP_FACTOR

Array = NDArray[np.float64]

#: Wall-clock seconds without a sample after which a sensor counts as silent. Well above
#: the burst spacing of Bluetooth LE notifications (≤ 0.1 s at 100 Hz).
SILENT_S = 0.5
#: How the status line names each sensor.
SENSOR_NAMES: dict[str, str] = {"upper": "upper-arm sensor", "lower": "forearm sensor"}
#: Session seconds for which a skipped bad sample stays in the status line.
OUTLIER_SHOWN_S = 1.0

#: One uncertain stretch of the time line: (start s, end s, ``Validity`` code).
Span = tuple[float, float, int]


class SensorSilence:
    """Wall-clock seconds since each sensor's sample count last changed."""

    def __init__(self) -> None:
        self._last: dict[str, tuple[int, float]] = {}

    def update(self, now_s: float, counts: Mapping[str, int]) -> dict[str, float]:
        """``counts`` (sensor → samples received so far) at wall time ``now_s`` (s):
        seconds each sensor has been silent (0 when its count just changed)."""
        out: dict[str, float] = {}
        for sensor, n in counts.items():
            prev = self._last.get(sensor)
            if prev is None or prev[0] != n:
                self._last[sensor] = (n, now_s)
                out[sensor] = 0.0
            else:
                out[sensor] = max(now_s - prev[1], 0.0)
        for sensor in set(self._last) - set(counts):
            del self._last[sensor]
        return out


@dataclass(frozen=True)
class Marks:
    """How the view shows the newest pose: each segment's state and the status line."""

    upper: Validity = Validity.OK
    lower: Validity = Validity.OK
    message: str = ""
    #: Uncertain stretches of the time line (session s), oldest first.
    spans: tuple[Span, ...] = ()

    @property
    def uncertain(self) -> bool:
        return bool(self.message) or self.upper != Validity.OK or self.lower != Validity.OK


def segment_states(step_flags: int) -> tuple[Validity, Validity]:
    """(upper, lower) drawing states of one sample from its ``STEP_*`` flags."""
    f = int(step_flags)
    both = bool(f & (STEP_GAP | STEP_NOT_INIT))

    def state(coast: int, reacq: int) -> Validity:
        if both or f & coast:
            return Validity.COASTING
        if f & reacq:
            return Validity.REACQUIRING
        return Validity.OK

    return state(STEP_COAST_U, STEP_REACQ_U), state(STEP_COAST_L, STEP_REACQ_L)


def uncertain_spans(t: ArrayLike, codes: ArrayLike, factor: float = GAP_FACTOR) -> list[Span]:
    """Stretches of ``t`` (s, sorted) whose samples are re-acquiring or worse (``codes``,
    ``Validity`` values; NaN counts as coasting), and every jump of the time line longer
    than ``factor`` × the median step (coasting: no sample at all). A coasting or outlier
    stretch starts at the sample before it (the line from there on is not measured)."""
    ta = np.asarray(t, dtype=np.float64)
    ca = np.asarray(codes, dtype=np.float64)
    if ta.size == 0:
        return []
    level = np.where(np.isfinite(ca), ca, float(Validity.COASTING)).astype(np.int64)
    level[level == Validity.CALIBRATION_DOUBTFUL] = Validity.OK
    spans: list[Span] = []
    edges = np.flatnonzero(np.diff(np.r_[0, level, 0]))
    for a, b in itertools.pairwise(edges):
        kind = int(level[a])
        if kind < Validity.REACQUIRING:
            continue
        start = ta[a - 1] if kind >= Validity.COASTING and a > 0 else ta[a]
        spans.append((float(start), float(ta[b - 1]), kind))
    if ta.size >= 3:
        dt = np.diff(ta)
        step = float(np.median(dt))
        if step > 0:
            for i in np.flatnonzero(dt > factor * step):
                spans.append((float(ta[i]), float(ta[i + 1]), int(Validity.COASTING)))
    spans.sort()
    return spans


def _seconds(s: float) -> str:
    return f"{s:.1f} s"


def _coasting_run_s(poses: Array, coast_bit: int) -> float:
    """Session seconds the newest rows have had ``coast_bit`` (or a gap) set."""
    flags = poses[:, col.STEP_FLAGS].astype(np.int64)
    hit = (flags & (coast_bit | STEP_GAP | STEP_NOT_INIT)) != 0
    if not hit[-1]:
        return 0.0
    clear = np.flatnonzero(~hit)
    first = int(clear[-1]) if clear.size else 0  # from the last measured sample on
    return float(poses[-1, col.T] - poses[first, col.T])


def live_marks(
    poses: Array,
    silent_s: Mapping[str, float],
    t_now: float | None = None,
    silent_after_s: float = SILENT_S,
) -> Marks:
    """The marks of the live view: ``poses`` the newest rows of the live ring (n, ≥
    ``len(LIVE_POSE_COLUMNS)``, oldest first, possibly none), ``silent_s`` each connected
    sensor's silence (wall s, ``SensorSilence``), ``t_now`` the session time the plots end
    at (s; default the newest pose)."""
    silent = [k for k in ("upper", "lower") if silent_s.get(k, 0.0) >= silent_after_s]
    have = len(poses) > 0
    t_end = t_now if t_now is not None else (float(poses[-1, col.T]) if have else None)
    spans = uncertain_spans(poses[:, col.T], poses[:, col.VALIDITY]) if have else []
    upper, lower = segment_states(int(poses[-1, col.STEP_FLAGS])) if have else (0, 0)
    parts: list[str] = []
    if "upper" in silent:
        # No pose comes without the upper-arm sensor: the arm stays where it was last tracked.
        names = " and ".join(SENSOR_NAMES[k] for k in silent)
        longest = max(silent_s[k] for k in silent)
        parts.append(f"{names}: no data for {_seconds(longest)} — arm shown where last tracked")
        upper = lower = Validity.COASTING
        if have and t_end is not None and t_end > float(poses[-1, col.T]):
            spans.append((float(poses[-1, col.T]), t_end, int(Validity.COASTING)))
    elif have:
        for sensor, state, bit in (
            ("upper", upper, STEP_COAST_U),
            ("lower", lower, STEP_COAST_L),
        ):
            segment = "arm" if sensor == "upper" else "forearm"
            if state == Validity.COASTING:
                run = max(_coasting_run_s(poses, bit), silent_s.get(sensor, 0.0))
                parts.append(
                    f"{SENSOR_NAMES[sensor]}: no data for {_seconds(run)} — "
                    f"{segment} position estimated"
                )
            elif state == Validity.REACQUIRING:
                parts.append(f"{SENSOR_NAMES[sensor]}: data back — heading re-acquiring")
        if "lower" in silent and lower == Validity.OK:
            parts.append(f"forearm sensor: no data for {_seconds(silent_s['lower'])}")
    elif silent:
        parts.append(f"{SENSOR_NAMES[silent[0]]}: no data for {_seconds(silent_s[silent[0]])}")
    if have:
        recent = poses[:, col.T] >= float(poses[-1, col.T]) - OUTLIER_SHOWN_S
        bad = recent & (poses[:, col.VALIDITY] == Validity.OUTLIER)
        if bad.any():
            parts.append(f"bad sample skipped at {float(poses[bad, col.T][-1]):.1f} s")
    merged = _merge(spans)
    return Marks(Validity(upper), Validity(lower), "; ".join(parts), tuple(merged))


def replay_marks(poses: Array, index: int, spans: tuple[Span, ...] = ()) -> Marks:
    """The marks of a replayed session at pose ``index`` (its rows as the live ring's)."""
    if not len(poses):
        return Marks(spans=spans)
    row = poses[index]
    upper, lower = segment_states(int(row[col.STEP_FLAGS]))
    parts = []
    for sensor, state in (("upper", upper), ("lower", lower)):
        if state == Validity.COASTING:
            parts.append(f"{SENSOR_NAMES[sensor]}: no data here — position estimated")
        elif state == Validity.REACQUIRING:
            parts.append(f"{SENSOR_NAMES[sensor]}: heading re-acquiring")
    return Marks(upper, lower, "; ".join(parts), spans)


def _merge(spans: list[Span]) -> list[Span]:
    """Spans sorted, overlapping ones of the same kind joined."""
    out: list[Span] = []
    for a, b, k in sorted(spans):
        if out and out[-1][2] == k and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b), k)
        else:
            out.append((a, b, k))
    return out
