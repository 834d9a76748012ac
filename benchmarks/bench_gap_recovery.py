"""Recovery from a 5 s gap in one sensor: how long the samples after it are marked
re-acquiring, and how far the samples marked ``ok`` after it are from the same session
without the gap.

    python benchmarks/bench_gap_recovery.py [--seeds 5] [--gap 25,30] [--realism skin,...]

Free movement, 45 s, the default tracker (``threedarm process``: constrained EKF, aligned
calibration from the still pose). Per seed and gap sensor: the time from the end of the
gap to the first ``ok`` sample, the wrist error (cm, mean over the ``ok`` samples from
there to the end) with and without the gap on the same times, their ratio, and the worst
0.5 s stretch of ``ok`` samples (ratio of the means). ``--realism`` adds realistic effects
(``sim.realistic``; the BLE outages and datasheet IMU errors are better left out here: the
first adds gaps of its own, the second dominates every error).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.pipeline import ProcessResult, TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.validity import Validity, sample_validity
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.sim.truth import TruthTrack

Array = NDArray[np.float64]


def without(s: SensorStream, t0: float, t1: float) -> SensorStream:
    """``s`` without its samples in [t0, t1) s."""
    k = (s.t < t0) | (s.t >= t1)
    extra = {n: v[k] for n, v in s.extra.items()}
    return SensorStream(s.t[k], s.acc[k], s.gyr[k], s.mag[k], extra)


def wrist_error_cm(truth_at: Callable[[Array], TruthTrack], out: ProcessResult) -> Array:
    """(N,) wrist position error, cm."""
    return np.asarray(np.linalg.norm(out.wrist - truth_at(out.t).wrist, axis=1) * 100.0)


def one(seed: int, sensor: str, gap: tuple[float, float], realism: Realism) -> dict[str, float]:
    cfg = SimConfig(movement=MovementSpec(kind="free"), duration_s=45.0, seed=seed, realism=realism)
    ses = simulate(cfg)
    base = process_session(ses.streams, TrackerConfig())
    streams = dict(ses.streams)
    streams[sensor] = without(streams[sensor], *gap)
    out = process_session(streams, TrackerConfig())
    v = sample_validity(out.step_flags, out.outlier)
    ok_after = (out.t >= gap[1]) & (v == Validity.OK)
    t_ok = float(out.t[ok_after][0])
    e = wrist_error_cm(ses.truth.at, out)
    eb = wrist_error_cm(ses.truth.at, base)
    base_after = base.t >= t_ok
    worst = 0.0
    for a in np.arange(t_ok, out.t[-1] - 0.5, 0.5):
        s = ok_after & (out.t >= a) & (out.t < a + 0.5)
        sb = (base.t >= a) & (base.t < a + 0.5)
        if s.any() and sb.any():
            worst = max(worst, float(e[s].mean() / eb[sb].mean()))
    return {
        "settle": t_ok - gap[1],
        "gap_cm": float(e[ok_after].mean()),
        "nogap_cm": float(eb[base_after].mean()),
        "worst": worst,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--gap", default="25,30", help="start,end of the gap in s")
    ap.add_argument("--realism", default="none", help="'none' or effect names, comma-separated")
    args = ap.parse_args(argv)
    gap = tuple(float(x) for x in args.gap.split(","))
    assert len(gap) == 2
    realism = Realism.parse(args.realism)
    t0 = time.perf_counter()
    print(f"5 s gap recovery, free movement 45 s, realism: {args.realism}")
    print()
    print("| seed | gap in | re-acquiring after the gap (s) | wrist, ok samples after (cm) "
          "| same, no gap (cm) | ratio | worst 0.5 s ratio |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    ratios: list[float] = []
    for seed in range(1, args.seeds + 1):
        for sensor in ("upper", "lower"):
            r = one(seed, sensor, (gap[0], gap[1]), realism)
            ratios.append(r["gap_cm"] / r["nogap_cm"])
            print(f"| {seed} | {sensor} | {r['settle']:.2f} | {r['gap_cm']:.2f} "
                  f"| {r['nogap_cm']:.2f} | {ratios[-1]:.2f} | {r['worst']:.1f} |")  # fmt: skip
    print()
    print(f"ratio mean {np.mean(ratios):.2f}, max {np.max(ratios):.2f} "
          f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
