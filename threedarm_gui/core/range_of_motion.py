"""Range of motion, repetitions and marked tasks, from joint-angle time series (deg).

* ROM: min / max / range of each angle over the tracked part of a session or a task.
* Repetitions: maxima of an angle whose *prominence* (how far the angle drops on both
  sides before rising higher) is at least ``prominence_deg`` — a rep is "out and back by
  at least that much". For each: the peak value and the duration, from leaving to coming
  back to 90 % of the way down (``scipy.signal.peak_widths``). Extension, adduction and
  supination are the negative side of their angles, so their reps are counted on ``−x``
  by the caller if wanted; the contract's counts are maxima.
* Tasks: spans of a session marked with a label, stored in the session sidecar under
  ``"tasks": [{"label": str, "t_start_s": float, "t_end_s": float}, …]`` (session clock).
* Normative ROM: the American Academy of Orthopaedic Surgeons' average values (AAOS,
  *Joint Motion: Method of Measuring and Recording*, 1965; as tabulated in Norkin & White,
  *Measurement of Joint Motion: A Guide to Goniometry*). Shoulder rotation is measured
  clinically with the arm abducted 90°, where the ISB axial rotation is that rotation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import find_peaks, peak_widths

from threedarm_gui.core import second_thread

Array = NDArray[np.float64]

#: Citation of ``NORMATIVE_ROM_DEG`` (shown in reports).
NORMATIVE_SOURCE = (
    "AAOS (American Academy of Orthopaedic Surgeons), Joint Motion: Method of Measuring "
    "and Recording, 1965; average values as given in Norkin & White, Measurement of Joint "
    "Motion"
)
#: Normal ROM (deg) per angle name and movement: ``(angle, side of zero, value)`` where
#: ``side`` is ``max`` (positive direction) or ``min`` (negative direction, value given
#: as a positive number of degrees).
NORMATIVE_ROM_DEG: dict[str, tuple[str, str, float]] = {
    "shoulder flexion": ("shoulder_flexion", "max", 180.0),
    "shoulder extension": ("shoulder_flexion", "min", 60.0),
    "shoulder abduction": ("shoulder_abduction", "max", 180.0),
    "shoulder internal rotation": ("shoulder_rotation", "max", 70.0),
    "shoulder external rotation": ("shoulder_rotation", "min", 90.0),
    "elbow flexion": ("elbow_flexion", "max", 150.0),
    "forearm pronation": ("forearm_pronation", "max", 80.0),
    "forearm supination": ("forearm_pronation", "min", 80.0),
}

DEFAULT_PROMINENCE_DEG = 20.0
#: Two reps closer than this (s) are one (tremor, noise on a plateau).
MIN_REP_INTERVAL_S = 0.4


@dataclass(frozen=True)
class Task:
    """A marked span of a session: ``label`` and times (s, session clock)."""

    label: str
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True)
class Rom:
    """Min, max and range (deg) of one angle; NaN when there are no samples."""

    min: float
    max: float

    @property
    def range(self) -> float:
        return self.max - self.min

    def to_json(self) -> dict[str, float]:
        return {"min": self.min, "max": self.max, "range": self.range}


@dataclass(frozen=True)
class Repetitions:
    """Peaks of one angle: count, peak values (deg) and durations (s) per rep."""

    peak_t_s: Array
    peak_deg: Array
    duration_s: Array

    @property
    def count(self) -> int:
        return int(self.peak_deg.shape[0])

    def to_json(self) -> dict[str, Any]:
        n = self.count
        return {
            "count": n,
            "peak_mean_deg": float(np.mean(self.peak_deg)) if n else None,
            "peak_std_deg": float(np.std(self.peak_deg)) if n else None,
            "duration_mean_s": float(np.mean(self.duration_s)) if n else None,
        }


def rom(x: Array) -> Rom:
    """ROM of the finite values of ``x`` (N,) deg."""
    v = x[np.isfinite(x)]
    if v.size == 0:
        return Rom(float("nan"), float("nan"))
    return Rom(float(np.min(v)), float(np.max(v)))


def repetitions(
    t: Array,
    x: Array,
    prominence_deg: float = DEFAULT_PROMINENCE_DEG,
    step: _MedianStep | None = None,
) -> Repetitions:
    """Repetitions of ``x`` (N,) deg on times ``t`` (N,) s (module doc). ``step``: the
    median time step of ``t``, worked out once for several angles on the same times."""
    ok = np.isfinite(x)
    if ok.all():  # (no copies of a whole session's series)
        dt = step.of_all() if step is not None else _median_step(t)
    else:
        t, x = t[ok], x[ok]
        dt = _median_step(t)
    if x.size < 3:
        e = np.empty(0)
        return Repetitions(e, e.copy(), e.copy())
    distance = max(1, round(MIN_REP_INTERVAL_S / dt)) if dt > 0 else 1
    peaks, _ = find_peaks(x, prominence=prominence_deg, distance=distance)
    if peaks.size == 0:
        e = np.empty(0)
        return Repetitions(e, e.copy(), e.copy())
    _, _, left, right = peak_widths(x, peaks, rel_height=0.9)
    idx = np.arange(t.size, dtype=np.float64)
    dur = np.interp(right, idx, t) - np.interp(left, idx, t)
    return Repetitions(t[peaks], x[peaks], dur)


def _median_step(t: Array) -> float:
    """Median time step (s) of ``t``; 1 for fewer than two samples."""
    return float(np.median(np.diff(t))) if t.size > 1 else 1.0


class _MedianStep:
    """:func:`_median_step` of ``t``, computed on first use only."""

    def __init__(self, t: Array) -> None:
        self._t = t
        self._dt: float | None = None

    def of_all(self) -> float:
        if self._dt is None:
            self._dt = _median_step(self._t)
        return self._dt


def tasks_from_meta(meta: Mapping[str, Any], source: str = "sidecar") -> list[Task]:
    """The ``"tasks"`` of a session sidecar (module doc); ``[]`` if absent.

    Raises ``ValueError`` naming ``source`` and the entry when an entry is malformed.
    """
    raw = meta.get("tasks")
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise ValueError(f"{source}: 'tasks' must be a list of {{label, t_start_s, t_end_s}}")
    out = []
    for i, item in enumerate(raw):
        try:
            task = Task(str(item["label"]), float(item["t_start_s"]), float(item["t_end_s"]))
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"{source}: tasks[{i}] needs 'label', 't_start_s' and 't_end_s' (s)"
            ) from None
        if not (np.isfinite(task.t_start_s) and task.t_end_s > task.t_start_s):
            raise ValueError(f"{source}: tasks[{i}] ({task.label!r}) ends before it starts")
        out.append(task)
    return out


def task_to_json(task: Task) -> dict[str, Any]:
    """A task as the sidecar stores it."""
    return {"label": task.label, "t_start_s": task.t_start_s, "t_end_s": task.t_end_s}


def with_task(meta: Mapping[str, Any], task: Task) -> dict[str, Any]:
    """A copy of sidecar ``meta`` with ``task`` added to its ``"tasks"`` (kept in time
    order); what a "Mark task" action or a replay selection writes back."""
    if not task.t_end_s > task.t_start_s:
        raise ValueError(f"task {task.label!r} ends before it starts")
    tasks = [*tasks_from_meta(meta), task]
    tasks.sort(key=lambda k: k.t_start_s)
    return {**meta, "tasks": [task_to_json(k) for k in tasks]}


@dataclass
class RomSummary:
    """ROM and repetitions of every angle over one span of a session."""

    label: str
    t_start_s: float
    t_end_s: float
    rom: dict[str, Rom]
    repetitions: dict[str, Repetitions]

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "rom_deg": {k: v.to_json() for k, v in self.rom.items()},
            "repetitions": {k: v.to_json() for k, v in self.repetitions.items()},
        }


def summarise(
    label: str,
    t: Array,
    angles: Mapping[str, Array],
    mask: NDArray[np.bool_] | None = None,
    prominence_deg: float = DEFAULT_PROMINENCE_DEG,
) -> RomSummary:
    """ROM and repetitions of each of ``angles`` (name → (N,) deg) where ``mask``."""
    m = np.ones(t.shape, dtype=bool) if mask is None else mask
    tm = t[m]
    step = _MedianStep(tm)

    def reps(v: Array) -> Repetitions:
        return repetitions(tm, v[m], prominence_deg, step)

    if tm.size >= PARALLEL_MIN_SAMPLES and len(angles) > 1 and second_thread.allowed():
        # A long session's angles two at once: scipy's peak search releases the GIL.
        from concurrent.futures import ThreadPoolExecutor

        step.of_all()  # once, before the threads
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="repetitions") as pool:
            found = dict(zip(angles, pool.map(reps, angles.values()), strict=True))
    else:
        found = {k: reps(v) for k, v in angles.items()}
    return RomSummary(
        label=label,
        t_start_s=float(tm[0]) if tm.size else float("nan"),
        t_end_s=float(tm[-1]) if tm.size else float("nan"),
        rom={k: rom(v[m]) for k, v in angles.items()},
        repetitions=found,
    )


#: Series of at least this many samples look for their repetitions in two threads.
PARALLEL_MIN_SAMPLES = 1 << 17


def normative_comparison(r: Mapping[str, Rom]) -> list[tuple[str, float, float]]:
    """``(movement, measured deg, normal deg)`` for each AAOS movement whose angle is in ``r``
    (measured in the direction of the movement: max, or −min for the negative side)."""
    out = []
    for movement, (angle, side, normal) in NORMATIVE_ROM_DEG.items():
        if angle not in r:
            continue
        v = r[angle].max if side == "max" else -r[angle].min
        out.append((movement, v, normal))
    return out
