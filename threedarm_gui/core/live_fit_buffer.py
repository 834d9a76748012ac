"""The samples a live self-calibration fits, and when it should try.

The live fits (:class:`~threedarm_gui.core.gyro_self_calibration.GyroSelfCalibrator`,
:class:`~threedarm_gui.core.accel_self_calibration.AccelSelfCalibrator`) run on the samples
that follow a calibration, as a file's fit runs on the start of the file: from the first
sample pushed (the pre-roll, ``preroll_s`` before the calibration) until ``span_s`` after the
pre-roll. They try on the upper sensor's time line: first ``first_s`` after the pre-roll,
then every ``retry_every_s``, and a last time when the span is covered.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from threedarm_gui.core.samples import UPPER, SensorStream

Row = tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]


class LiveFitBuffer:
    """Per sensor of ``sensors`` the buffered rows (t s, acc m/s², gyr rad/s, mag µT)."""

    def __init__(
        self,
        sensors: tuple[str, ...],
        *,
        preroll_s: float,
        span_s: float,
        first_s: float,
        retry_every_s: float,
    ) -> None:
        self.preroll_s = preroll_s
        self.span_s = span_s
        self.first_s = first_s
        self.retry_every_s = retry_every_s
        self.rows: dict[str, list[Row]] = {s: [] for s in sensors}
        self.t0: float | None = None  # the first sample's time (s)
        self._t_last_try: float | None = None

    def add(self, sample: Any) -> Literal["wait", "try", "final"]:
        """Buffer one ``ImuSample``; whether the fit should try now (``final``: the span is
        covered, the last try)."""
        if sample.sensor not in self.rows:
            return "wait"
        if self.t0 is None:
            self.t0 = float(sample.t)
        t_end = self.t0 + self.preroll_s + self.span_s
        if sample.t < t_end:
            self.rows[sample.sensor].append((float(sample.t), sample.acc, sample.gyr, sample.mag))
        if sample.sensor != UPPER:
            return "wait"
        due = self._t_last_try is None or sample.t - self._t_last_try >= self.retry_every_s
        final = sample.t >= t_end
        if (due and sample.t - self.t0 >= self.preroll_s + self.first_s) or final:
            self._t_last_try = float(sample.t)
            return "final" if final else "try"
        return "wait"

    def streams(self, names: Any = None) -> dict[str, SensorStream]:
        """The buffered rows of ``names`` (default all) as streams in time order."""
        out = {}
        for name in self.rows if names is None else names:
            rows = self.rows[name]
            t = np.array([r[0] for r in rows], dtype=np.float64)
            acc, gyr, mag = (
                np.array([r[k] for r in rows], dtype=np.float64).reshape(-1, 3) for k in (1, 2, 3)
            )
            o = np.argsort(t, kind="stable")
            out[name] = SensorStream(t[o], acc[o], gyr[o], mag[o])
        return out

    def clear(self) -> None:
        self.rows = {s: [] for s in self.rows}


class LiveSelfCalibration:
    """Base of the live self-calibrations: :meth:`push` buffers a sample in ``_buf`` and,
    when a try is due, calls :meth:`_attempt` (``final`` on the last one), which sets
    :attr:`done` when the fit has decided."""

    _buf: LiveFitBuffer
    done: bool

    def push_many(self, samples: list[Any]) -> bool:
        """Buffer ``samples`` (``ImuSample``); may fit (up to about a second). Returns
        :attr:`done`."""
        for s in samples:
            self.push(s)
        return self.done

    def push(self, sample: Any) -> None:
        if self.done:
            return
        when = self._buf.add(sample)
        if when != "wait":
            self._attempt(when == "final")

    def _attempt(self, final: bool) -> None:
        raise NotImplementedError
