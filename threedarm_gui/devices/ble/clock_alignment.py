"""Mapping device clocks to the session clock, and counting lost and duplicate samples.

Each device gets a ``ClockAligner``. Every sample has a position ``x`` (s) on the device's
own time line:

- device timestamp (Movella DOT: u32 µs, unwrapped);
- sample counter × period (a Pandlet profile may declare a counter; unwrapped modulo
  its width, using arrival times to resolve wraps across a link gap);
- otherwise (Thingy:52, WitMotion) the running sample index × nominal period, with the
  index advanced across a link gap (and on a persistent delay) by the elapsed time. After
  a gap, ``feed`` holds the first ``hold_after_gap_s`` of samples and takes the jump from
  their earliest arrival relative to the fit (the lower envelope again): one slow first
  notification after a reconnect must not shift the whole segment by one period.

The session time is ``t = a + b·x``, refitted online over a sliding window of
(x, arrival) pairs: ``b`` (drift, s per device s) by least squares, ``a`` as the lower
envelope ``min(arrival − b·x)`` because a notification can arrive late but never before
the sample was taken. Both sensors thus share one latency floor, so their times agree to
within the spread of that floor (a few ms), well under one sample period.
Output times are strictly increasing per device.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np


class SessionClock:
    """Seconds since ``t0`` on ``time.monotonic`` — the clock every sample is mapped to."""

    def __init__(self, t0_monotonic: float | None = None) -> None:
        self.t0 = time.monotonic() if t0_monotonic is None else t0_monotonic

    def now(self) -> float:
        return time.monotonic() - self.t0

    def from_monotonic(self, t_monotonic: float) -> float:
        return t_monotonic - self.t0


@dataclass(frozen=True, slots=True)
class AlignedTime:
    """``t`` s on the session clock; ``seq`` sample index on the device time line;
    ``lost_before`` samples missing just before this one."""

    t: float
    seq: int
    lost_before: int


T = TypeVar("T")


class ClockAligner(Generic[T]):
    """Online device-to-session clock fit for one device (see module docstring).

    ``period_s``: nominal sample period; ``counter_modulus`` / ``device_time_wrap_s``
    select the counter / timestamp mode (neither: arrival mode); ``window`` points in the
    fit; ``max_drift``: bound on |b − 1|; ``min_fit_span_s``: device time the window must
    span before the drift is fitted (b = 1 until then; 2 s in arrival mode, else 5 s);
    ``hold_after_gap_s``: arrival span (s) ``feed`` holds after a gap in arrival mode
    (0: decide from the first sample, as ``push`` always does). ``T``: what ``feed``
    carries along with each sample (e.g. the decoded values).
    """

    def __init__(
        self,
        period_s: float,
        counter_modulus: int | None = None,
        device_time_wrap_s: float | None = None,
        window: int = 2000,
        refit_every: int = 25,
        max_drift: float | None = None,
        min_fit_span_s: float | None = None,
        hold_after_gap_s: float = 0.3,
    ) -> None:
        self.period_s = period_s
        self.counter_modulus = counter_modulus
        self.device_time_wrap_s = device_time_wrap_s
        self.mode = (
            "time"
            if device_time_wrap_s is not None
            else "counter"
            if counter_modulus
            else "arrival"
        )
        # Crystal drift is ≤ 1000 ppm; a nominal rate can be a few % off the real one.
        self.max_drift = (
            max_drift if max_drift is not None else (0.05 if self.mode == "arrival" else 1e-3)
        )
        self.refit_every = refit_every
        # A slope from a shorter span is noisier than the drift it would correct.
        # Arrival mode fits sooner: its nominal rate can be off by more than a clock drifts.
        self.min_fit_span_s = (
            min_fit_span_s if min_fit_span_s is not None else 2.0 if self.mode == "arrival" else 5.0
        )
        self._fitted = False
        self._pts: deque[tuple[float, float]] = deque(maxlen=window)
        self._a: float | None = None
        self._b = 1.0
        self._since_fit = 0
        self._last_x: float | None = None
        self._last_raw: float | None = None
        self._wraps = 0
        self._x0: float | None = None
        self._count = 0  # unwrapped counter or sample index
        self._last_arrival: float | None = None
        self._last_t = -np.inf
        self._new_segment = False
        # A delay must persist this long to count as loss (stalls of a few 100 ms happen).
        self._late: deque[float] = deque(maxlen=max(20, round(1.5 / period_s)))
        self.hold_after_gap_s = hold_after_gap_s
        self._held: list[tuple[float, T | None]] = []
        self._ready: list[tuple[AlignedTime, T | None]] = []
        self._step_after_gap: int | None = None
        self.lost = 0
        self.duplicates = 0

    @property
    def offset_s(self) -> float:
        return 0.0 if self._a is None else self._a

    @property
    def drift(self) -> float:
        """Fitted b − 1 (session s per device s, minus one)."""
        return self._b - 1.0

    def new_segment(self) -> None:
        """The link was down: the next sample follows a gap of unknown length."""
        if self._held:  # held from the previous gap: settle them before this one
            self._ready = self.release_held()  # (it empties ``_ready`` into its result)
        self._new_segment = True
        self._late.clear()

    @property
    def held(self) -> int:
        """Samples ``feed`` is holding until the index after a gap is settled."""
        return len(self._held)

    def feed(
        self,
        arrival_s: float,
        device_time_s: float | None = None,
        counter: int | None = None,
        item: T | None = None,
    ) -> list[tuple[AlignedTime, T | None]]:
        """Like ``push`` but returns the samples that are ready, each with its ``item``: none
        while the first ``hold_after_gap_s`` after a gap are held (arrival mode), then all
        of them at once (in order)."""
        ready, self._ready = self._ready, []
        holding = self.mode == "arrival" and self.hold_after_gap_s > 0 and self._last_x is not None
        if holding and (self._new_segment or self._held):
            self._held.append((arrival_s, item))
            span = arrival_s - self._held[0][0]
            # A burst spans no time but its last packet is the freshest: enough of them do.
            enough = len(self._held) >= max(10, 2 * round(self.hold_after_gap_s / self.period_s))
            if span >= self.hold_after_gap_s or enough:
                return ready + self.release_held()
            return ready
        a = self.push(arrival_s, device_time_s, counter)
        return ready if a is None else [*ready, (a, item)]

    def release_held(self) -> list[tuple[AlignedTime, T | None]]:
        """Settle the index after a gap from the held samples and time them (also call it
        when the stream stops, so nothing stays held)."""
        held, self._held = self._held, []
        ready, self._ready = self._ready, []
        if not held:
            return ready
        p = self.period_s * self._b
        # Sample j of the segment is at index count + step + j; latency and losses only
        # make an arrival later than that, so the earliest one (relative) tells the step.
        late = min(
            arr - self.predict((self._count + 1 + j) * self.period_s)
            for j, (arr, _) in enumerate(held)
        )
        self._step_after_gap = max(1, 1 + round(late / p))
        out = ready
        for arr, item in held:
            a = self.push(arr)
            if a is not None:
                out.append((a, item))
        return out

    def predict(self, x: float) -> float:
        return (0.0 if self._a is None else self._a) + self._b * x

    def push(
        self, arrival_s: float, device_time_s: float | None = None, counter: int | None = None
    ) -> AlignedTime | None:
        """Time one sample that arrived at ``arrival_s`` (session s); None if a duplicate."""
        x, lost = self._position(arrival_s, device_time_s, counter)
        if x is None:
            self.duplicates += 1
            return None
        self.lost += lost
        self._last_x = x
        self._last_arrival = arrival_s
        self._new_segment = False
        self._pts.append((x, arrival_s))
        if self._a is None or arrival_s - self._b * x < self._a:
            self._a = arrival_s - self._b * x  # lower envelope moves down at once
        self._since_fit += 1
        # No refit while a possible loss is being confirmed: its points would bend the slope.
        q = max(5, round(0.25 / self.period_s))  # longer than a connection interval
        suspect = len(self._late) >= q and (
            min(itertools.islice(reversed(self._late), q)) > 0.75 * self.period_s * self._b
        )
        if (
            self._since_fit >= self.refit_every
            and len(self._pts) >= 2 * self.refit_every
            and not suspect
        ):
            self._refit()
        t = max(self.predict(x), self._last_t + 1e-6)
        self._last_t = t
        return AlignedTime(t=t, seq=round(x / self.period_s), lost_before=lost)

    def _refit(self) -> None:
        self._since_fit = 0
        pts = np.asarray(self._pts, dtype=np.float64)
        x, y = pts[:, 0], pts[:, 1]
        if x[-1] - x[0] > max(10 * self.period_s, self.min_fit_span_s):
            # Slope through the lower envelope (the earliest arrival of each chunk), not
            # through all points: batching and stalls only ever delay arrivals.
            chunks = np.array_split(np.arange(x.size), 8)
            idx = np.array([c[np.argmin(y[c] - x[c])] for c in chunks if c.size])
            b = float(np.polyfit(x[idx], y[idx], 1)[0])
            self._b = min(max(b, 1.0 - self.max_drift), 1.0 + self.max_drift)
            self._fitted = True
        self._a = float(np.min(y - self._b * x))

    def _position(
        self, arrival_s: float, device_time_s: float | None, counter: int | None
    ) -> tuple[float | None, int]:
        p = self.period_s
        if self.mode == "time":
            if device_time_s is None:
                raise ValueError("this device's samples need a device timestamp")
            wrap = self.device_time_wrap_s or 0.0
            if self._last_raw is not None and device_time_s - self._last_raw < -wrap / 2:
                self._wraps += 1
            self._last_raw = device_time_s
            if self._x0 is None:
                self._x0 = device_time_s
            x = device_time_s + self._wraps * wrap - self._x0
            if self._last_x is None:
                return x, 0
            if x <= self._last_x + 0.5 * p:
                return None, 0
            return x, max(0, round((x - self._last_x) / p) - 1)
        if self.mode == "counter":
            if counter is None:
                raise ValueError("this device's samples need a counter")
            m = self.counter_modulus or 1
            if self._last_raw is None:
                self._last_raw = float(counter)
                self._count = 0
                return 0.0, 0
            d = (counter - int(self._last_raw)) % m
            if self._new_segment and self._last_arrival is not None:
                # Resolve whole wraps missed while the link was down from the elapsed time.
                expected = (arrival_s - self._last_arrival) / (p * self._b)
                d += m * max(0, round((expected - d) / m))
            elif d == 0 or d > m // 2:
                return None, 0  # repeated or older than the last one
            self._last_raw = float(counter)
            self._count += d
            return self._count * p, d - 1
        # Arrival mode: the index advances by one, or by the elapsed time after a gap.
        if self._last_x is None:
            self._count = 0
            return 0.0, 0
        step = 1
        if self._new_segment and self._step_after_gap is not None:
            step, self._step_after_gap = self._step_after_gap, None
        elif self._new_segment:
            late = arrival_s - self.predict((self._count + 1) * p)
            # Latency only ever adds to ``late``: round down (with a margin for jitter of
            # the envelope itself) so a slow first notification does not skip an index.
            step = max(1, 1 + math.floor(late / (p * self._b) + 0.3))
        else:
            late = arrival_s - self.predict((self._count + 1) * p)
            if self._fitted:  # before the rate is known a delay may be a rate error
                self._late.append(late)
            # A persistent delay of most of a period means samples went missing.
            if len(self._late) == self._late.maxlen and min(self._late) > 0.75 * p * self._b:
                step = 1 + round(min(self._late) / (p * self._b))
                self._late.clear()
        self._count += step
        return self._count * p, step - 1
