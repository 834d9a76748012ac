"""How far each tracked sample can be trusted: one validity state per output sample.

States, most severe first (a sample gets the first that applies):

* ``outlier`` — a bad sample (see ``core.screening``) was skipped at this sample;
* ``coasting`` — a sensor is missing (a gap, or no valid sample of both sensors yet): the
  segment is carried on by prediction alone and its error grows;
* ``reacquiring`` — after coasting, the segment's heading waits for a magnetometer fix, and
  then the filter settles (``ArmEkfParams.settle_variance_ratio``: the restarted estimate
  still carries the fix's error, the other segment what it gathered without the elbow
  constraint);
* ``calibration_doubtful`` — tracking is normal but the calibration failed a check;
* ``ok``.

Commands that write tracked samples (``threedarm process``, ``threedarm angles``) add a
``validity`` column with these codes (the integer values of :class:`Validity`), print
one summary line per problem kind on stderr (:func:`summary_lines`) and exit with
:data:`EXIT_LOW_VALIDITY` when less than ``min_valid`` of the session is ``ok`` or
``calibration_doubtful`` (:func:`session_valid`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core.ekf_layout import (
    STEP_COAST_L,
    STEP_COAST_U,
    STEP_GAP,
    STEP_NOT_INIT,
    STEP_REACQ_L,
    STEP_REACQ_U,
)

#: Exit status of a command whose session is valid for less than the threshold.
EXIT_LOW_VALIDITY = 4
#: Default share of the session that must be valid (``ok`` or ``calibration_doubtful``).
MIN_VALID_FRACTION = 0.9


class Validity(IntEnum):
    """Validity state of one sample; the value orders severity (higher is worse)."""

    OK = 0
    CALIBRATION_DOUBTFUL = 1
    REACQUIRING = 2
    COASTING = 3
    OUTLIER = 4

    @property
    def label(self) -> str:
        """The name written in the ``validity`` column."""
        return self.name.lower()


_COAST = STEP_COAST_U | STEP_COAST_L | STEP_GAP | STEP_NOT_INIT
_REACQ = STEP_REACQ_U | STEP_REACQ_L


def sample_validity(
    step_flags: ArrayLike, outlier: ArrayLike, calibration_doubtful: bool = False
) -> NDArray[np.int8]:
    """(N,) :class:`Validity` codes from the tracker's per-sample ``step_flags`` and
    ``outlier`` marks (``ProcessResult`` / ``ArmPose``) and the calibration's verdict."""
    flags = np.asarray(step_flags, dtype=np.int64)
    out = np.full(flags.shape, Validity.CALIBRATION_DOUBTFUL if calibration_doubtful else 0)
    out[(flags & _REACQ) != 0] = Validity.REACQUIRING
    out[(flags & _COAST) != 0] = Validity.COASTING
    out[np.asarray(outlier, dtype=bool)] = Validity.OUTLIER
    return out.astype(np.int8)


def labels(codes: ArrayLike) -> NDArray[np.str_]:
    """The ``validity`` column: each code's :attr:`Validity.label`."""
    names = np.array([v.label for v in Validity])
    out: NDArray[np.str_] = names[np.asarray(codes, dtype=np.int64)]
    return out


@dataclass(frozen=True)
class Problem:
    """One kind of problem over a session: how many samples and when (s, first–last)."""

    kind: Validity
    samples: int
    spans: tuple[tuple[float, float], ...]


def problems(t: ArrayLike, codes: ArrayLike) -> list[Problem]:
    """The problem kinds present, most severe first, with their runs of samples. A run that
    starts after a gap in the time base starts at the sample before it."""
    ta = np.asarray(t, dtype=np.float64)
    ca = np.asarray(codes, dtype=np.int64)
    out = []
    for kind in sorted(Validity, reverse=True):
        if kind == Validity.OK:
            continue
        hit = ca == kind
        if not hit.any():
            continue
        edges = np.flatnonzero(np.diff(np.r_[0, hit.astype(np.int8), 0]))
        spans = []
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            start = ta[a - 1] if kind == Validity.COASTING and a > 0 else ta[a]
            spans.append((float(start), float(ta[b - 1])))
        out.append(Problem(kind, int(hit.sum()), tuple(spans)))
    return out


def summary_lines(t: ArrayLike, codes: ArrayLike, max_spans: int = 5) -> list[str]:
    """One line per problem kind: ``coasting: 250 samples (2.5 %) at 30.00–31.00 s, ...``."""
    n = max(int(np.asarray(codes).shape[0]), 1)
    lines = []
    for p in problems(t, codes):
        shown = ", ".join(
            f"{a:.2f}–{b:.2f} s" if b > a else f"{a:.2f} s" for a, b in p.spans[:max_spans]
        )
        more = f" and {len(p.spans) - max_spans} more" if len(p.spans) > max_spans else ""
        lines.append(
            f"{p.kind.label}: {p.samples} samples ({100.0 * p.samples / n:.1f} %) at {shown}{more}"
        )
    return lines


def valid_fraction(codes: ArrayLike) -> float:
    """Share of samples that are ``ok`` or ``calibration_doubtful`` (1.0 for none)."""
    ca = np.asarray(codes, dtype=np.int64)
    if ca.size == 0:
        return 1.0
    return float(np.mean(ca <= Validity.CALIBRATION_DOUBTFUL))


def session_valid(codes: ArrayLike, min_valid: float = MIN_VALID_FRACTION) -> bool:
    """Whether at least ``min_valid`` of the session is valid."""
    return valid_fraction(codes) >= min_valid


def session_report(
    prog: str, t: ArrayLike, codes: ArrayLike, min_valid: float = MIN_VALID_FRACTION
) -> tuple[list[str], int]:
    """What a command prints on stderr about the validity of its output, and its exit
    status: a ``PROG: warning: ...`` line per problem kind, then, below ``min_valid``, a
    ``PROG: error: ...`` line and :data:`EXIT_LOW_VALIDITY` (else 0)."""
    lines = [f"{prog}: warning: {line}" for line in summary_lines(t, codes)]
    share = valid_fraction(codes)
    if share >= min_valid:
        return lines, 0
    lines.append(
        f"{prog}: error: only {100.0 * share:.1f} % of the session is valid (at least "
        f"{100.0 * min_valid:.0f} % needed); the output is written, check the validity column"
    )
    return lines, EXIT_LOW_VALIDITY
