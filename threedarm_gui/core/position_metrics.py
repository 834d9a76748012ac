"""Position accuracy as in thesis Table 3.2: per joint the mean, standard deviation and
maximum of the Euclidean distance (cm) between estimated and reference positions, after
optional lag alignment (thesis 3.7.2.2: shift the reference to the best fit)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JointError:
    """Euclidean error statistics of one joint, in cm, over ``n`` samples."""

    joint: str
    mean_cm: float
    std_cm: float
    max_cm: float
    rms_cm: float
    n: int


def resample(t_ref: Array, values: Array, t: Array) -> Array:
    """Linear interpolation of ``values`` (M, k) given at ``t_ref`` (M,) onto ``t`` (N,);
    NaN outside the reference's time span (never extrapolated)."""
    out = np.column_stack([np.interp(t, t_ref, values[:, j]) for j in range(values.shape[1])])
    out[(t < t_ref[0]) | (t > t_ref[-1])] = np.nan
    return out


def joint_error(joint: str, est: Array, ref: Array) -> JointError:
    """Statistics of ``|est − ref|`` (N, 3) in m, NaN rows ignored; reported in cm."""
    d = np.linalg.norm(est - ref, axis=1)
    d = d[np.isfinite(d)] * 100.0
    if d.size == 0:
        raise ValueError(f"no overlapping samples to compare for the {joint}")
    return JointError(
        joint,
        float(d.mean()),
        float(d.std()),
        float(d.max()),
        float(np.sqrt(np.mean(d**2))),
        int(d.size),
    )


def best_lag_s(
    t: Array, est: Array, t_ref: Array, ref: Array, max_lag_s: float, step_s: float | None = None
) -> float:
    """Lag (s) to add to the reference's times that minimises the mean distance, searched in
    ``[−max_lag_s, max_lag_s]`` (the thesis's lag correction, 3.7.2.2)."""
    if max_lag_s <= 0:
        return 0.0
    if step_s is None:
        step_s = float(np.median(np.diff(t)))
    best, best_lag = np.inf, 0.0
    for lag in np.arange(-max_lag_s, max_lag_s + step_s / 2, step_s):
        r = resample(t_ref + lag, ref, t)
        d = np.linalg.norm(est - r, axis=1)
        m = float(np.nanmean(d)) if np.any(np.isfinite(d)) else np.inf
        if m < best:
            best, best_lag = m, float(lag)
    return best_lag


def evaluate_positions(
    t: Array,
    joints: dict[str, Array],
    t_ref: Array,
    ref_joints: dict[str, Array],
    *,
    max_lag_s: float = 0.0,
    t_from: float | None = None,
) -> tuple[list[JointError], float]:
    """Errors per joint (``joints`` and ``ref_joints`` map names to (N, 3) m arrays) and the
    lag (s) applied; samples before ``t_from`` are excluded (e.g. the still pose)."""
    sel = np.ones(t.shape, dtype=bool) if t_from is None else t >= t_from
    names = [j for j in joints if j in ref_joints]
    if not names:
        raise ValueError("no joint appears in both the estimate and the reference")
    stacked = np.hstack([joints[j][sel] for j in names])
    stacked_ref = np.hstack([ref_joints[j] for j in names])
    lag = best_lag_s(t[sel], stacked, t_ref, stacked_ref, max_lag_s)
    out = []
    for j in names:
        r = resample(t_ref + lag, ref_joints[j], t[sel])
        out.append(joint_error(j, joints[j][sel], r))
    return out, lag


def format_table(errors: list[JointError], title: str = "") -> str:
    """The thesis's Table 3.2 layout as plain text."""
    lines = [title] if title else []
    lines.append(f"{'joint':<8}{'mean cm':>9}{'std cm':>9}{'max cm':>9}{'rms cm':>9}{'n':>9}")
    for e in errors:
        lines.append(
            f"{e.joint:<8}{e.mean_cm:>9.2f}{e.std_cm:>9.2f}{e.max_cm:>9.2f}{e.rms_cm:>9.2f}{e.n:>9d}"
        )
    return "\n".join(lines)
