"""Accuracy on simulated sessions: every filter, every movement, several seeds.

    python benchmarks/bench_accuracy.py [--seeds 3] [--quick]

Prints per case and filter the elbow and wrist Euclidean error (cm) after the still pose:
mean over seeds of the per-run mean and std, and the max over seeds of the per-run max.
Cases: the thesis tests (aligned sensors, default noise model incl. hard iron), free
movement, elbow flexion + pronation, free movement with magnetic disturbances on both
sensors, free movement with a moving shoulder (the filters assume a fixed one), and a long
free-movement session. ``--cases`` picks cases by name prefix (comma-separated).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.sim import MagneticDisturbance, MovementSpec, SensorModel, SimConfig, simulate

FILTERS = ("ekf", "ekf-unconstrained", "ekf-thesis-lowpass", "3darm", "vqf", "complementary")
#: The thesis's pre-processing (3.3.1): 1 Hz low-pass on the accelerometer instead of the
#: motion compensation, to measure what it costs.
VARIANTS = {
    "ekf-thesis-lowpass": ("ekf", ArmEkfParams(lowpass_hz=1.0, compensate_acceleration=False)),
}


def cases(quick: bool) -> list[tuple[str, SimConfig]]:
    long_s = 300.0 if quick else 1800.0
    dist = SensorModel(
        disturbances=(
            MagneticDisturbance("upper", 30.0, 45.0, (15.0, -10.0, 5.0)),
            MagneticDisturbance("lower", 60.0, 80.0, (-20.0, 10.0, 10.0)),
        )
    )
    return [
        ("test1", SimConfig(movement=MovementSpec(kind="test1"))),
        ("test2", SimConfig(movement=MovementSpec(kind="test2"))),
        ("test3", SimConfig(movement=MovementSpec(kind="test3"))),
        ("free 60 s", SimConfig(movement=MovementSpec(kind="free"), duration_s=70.0)),
        ("flexpron 60 s", SimConfig(movement=MovementSpec(kind="flexpron"), duration_s=70.0)),
        (
            "free, magnet",
            SimConfig(movement=MovementSpec(kind="free"), duration_s=100.0, sensors=dist),
        ),
        (
            "shoulder 2 cm",
            SimConfig(movement=MovementSpec(kind="free"), duration_s=70.0, shoulder_rms_m=0.02),
        ),
        (
            f"free {long_s / 60:.0f} min",
            SimConfig(movement=MovementSpec(kind="free"), duration_s=long_s),
        ),
    ]


def errors(cfg: SimConfig, filt: str) -> tuple[np.ndarray, np.ndarray]:
    res = simulate(cfg)
    assert res.truth is not None
    name, params = VARIANTS.get(filt, (filt, ArmEkfParams()))
    out = process_session(
        res.streams,
        TrackerConfig(upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m,
                      side=cfg.side, filter=name, ekf=params),
    )  # fmt: skip
    truth = res.truth.at(out.t)
    sel = out.t >= out.t[0] + cfg.movement.still_s
    e = np.linalg.norm(out.elbow - truth.elbow, axis=1)[sel] * 100
    w = np.linalg.norm(out.wrist - truth.wrist, axis=1)[sel] * 100
    return e, w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="shorter long-session case")
    ap.add_argument("--filters", default=",".join(FILTERS))
    ap.add_argument("--cases", default="", help="only cases whose names start with these")
    args = ap.parse_args()
    filters = args.filters.split(",")
    wanted = [c for c in args.cases.split(",") if c]
    t0 = time.perf_counter()
    print(f"elbow / wrist error in cm after the still pose; {args.seeds} seeds; aligned sensors")
    print(f"{'case':<16}{'filter':<19}{'elbow mean':>11}{'std':>7}{'max':>7}"
          f"{'wrist mean':>12}{'std':>7}{'max':>7}")  # fmt: skip
    for name, base in cases(args.quick):
        if wanted and not any(name.startswith(w) for w in wanted):
            continue
        for filt in filters:
            stats = []
            for seed in range(1, args.seeds + 1):
                e, w = errors(replace(base, seed=seed), filt)
                stats.append((e.mean(), e.std(), e.max(), w.mean(), w.std(), w.max()))
            s = np.array(stats)
            print(f"{name:<16}{filt:<19}{s[:, 0].mean():>11.2f}{s[:, 1].mean():>7.2f}"
                  f"{s[:, 2].max():>7.2f}{s[:, 3].mean():>12.2f}{s[:, 4].mean():>7.2f}"
                  f"{s[:, 5].max():>7.2f}")  # fmt: skip
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
