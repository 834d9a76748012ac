"""Accuracy on simulated sessions: the realistic mode first, then the ideal one.

    python benchmarks/bench_accuracy.py [--seeds 10] [--first-seed 1] [--ideal-seeds 3] [--quick]

``--first-seed 101 --seeds 12`` runs the held-out sessions (seeds 101–112), on which no
choice was made and nothing was tuned; the README's tables are seeds 1–10.

**Realistic table** (``sim.realistic``): one session per condition and seed (each realistic
effect on its own, then all together; sensors aligned up to the strap errors): 10 s still
pose, the calibration swing, rest, 60 s of free movement. Each file is tracked three ways,
side by side: 3DArm in aligned mode (given lengths; headings refined from the elbow as
``threedarm process`` does), 3DArm after its swing calibration
(lengths not given: estimated), and the naive reference (``reference_pipeline``: per-sensor
VQF + still-pose alignment, given lengths). Errors are elbow / wrist Euclidean errors (cm)
over the free movement, against the true joint positions, at the upper sensor's true sample
times (a latency common to both sensors is not an error): the mean over seeds of each run's
mean and, in brackets, the worst seed's mean; ``max`` the largest error of any seed. The
soft-tissue floor is the error of forward kinematics with the true lengths and the true
sensor orientations, turned by the static mounting only: what a tracker that knew
everything but the wobble would get.

**Outages table** (conditions with BLE outages, 3DArm aligned): the wrist error inside the
outages (either sensor missing), outside them and their first 2 s, and the recovery: for
each outage that ends in the free movement, the mean wrist error over the second after its
first 2 s (from 2 to 3 s after its end, outside other outages and their 2 s) divided by the
error of the same session recorded without outages at the same times (the issue's target:
within 2x): the worst and the median ratio over all outages of all seeds, and the share of
outages within 2x.

**Ideal table**: every filter, every movement, ``--ideal-seeds`` seeds: mean over seeds of
the per-run mean and std, and the max over seeds of the per-run max. Cases: the thesis tests
(aligned sensors, default noise model incl. hard iron), free movement, elbow flexion +
pronation, free movement with magnetic disturbances on both sensors, free movement with a
moving shoulder (the filters assume a fixed one), and a long free-movement session.
``--cases`` picks ideal cases by name prefix (comma-separated); ``--skip-ideal`` and
``--skip-realistic`` leave a table out.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference_pipeline import reference_track

from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.imu_calibration import ImuCalibration, calibrate_imu
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.swing_calibration import (
    SENSOR_TO_JOINT_M,
    SwingCalibrationResult,
    calibrate_swing,
)
from threedarm_gui.core.tracking_setup import swing_rerun, tracking_setup
from threedarm_gui.sim import (
    EFFECTS,
    ArmSimulator,
    MagneticDisturbance,
    MovementSpec,
    Realism,
    SensorModel,
    SimConfig,
    simulate,
)
from threedarm_gui.sim.simulate import SimResult
from threedarm_gui.storage.imu_calibration_file import corrected_streams

FILTERS = ("ekf", "ekf-unconstrained", "ekf-thesis-lowpass", "3darm", "vqf", "complementary")
#: The thesis's pre-processing (3.3.1): 1 Hz low-pass on the accelerometer instead of the
#: motion compensation, to measure what it costs.
VARIANTS = {
    "ekf-thesis-lowpass": ("ekf", ArmEkfParams(lowpass_hz=1.0, compensate_acceleration=False)),
}
#: Realistic conditions: each effect alone, then all of them; the sensor errors again with
#: each sensor calibrated first (``threedarm imu-calibrate``, last element True).
CONDITIONS: tuple[tuple[str, tuple[str, ...], bool], ...] = (
    *((e, (e,), False) for e in EFFECTS),
    ("all together", EFFECTS, False),
    ("imu (sensors calibrated)", ("imu",), True),
    ("all together (sensors calibrated)", EFFECTS, True),
)
#: Effects of the sensor-calibration recording: the sensors held in the hand (no skin, strap
#: or soft tissue), in the same radio conditions.
CALIBRATION_EFFECTS = ("imu", "outages")
FREE_S = 60.0


def realistic_config(effects: tuple[str, ...], seed: int) -> SimConfig:
    return SimConfig(
        movement=MovementSpec(kind="swing", free_after=True),
        seed=seed,
        duration_s=10.0 + 7.0 + 5.0 + FREE_S,
        realism=Realism(effects),
    )


@dataclass
class Errors:
    """Per-run elbow / wrist mean and max (cm)."""

    elbow: float
    wrist: float
    wrist_max: float


def _errors(sim: ArmSimulator, res: SimResult, t: np.ndarray, elbow: np.ndarray,
            wrist: np.ndarray) -> Errors:  # fmt: skip
    clock = sim.clocks.get("upper")
    t_true = t - clock(t) if clock is not None else t
    assert res.truth is not None
    truth = res.truth.at(t_true)
    sel = (truth.phase == "moving") & (t_true <= res.truth.t[-1])
    e = np.linalg.norm(elbow - truth.elbow, axis=1)[sel] * 100
    w = np.linalg.norm(wrist - truth.wrist, axis=1)[sel] * 100
    return Errors(float(e.mean()), float(w.mean()), float(w.max()))


def soft_tissue_floor(sim: ArmSimulator, res: SimResult) -> Errors:
    """Forward kinematics of the true sensor orientations turned by the static mounting
    (mounting ⊗ strap) only, with the true lengths, against the truth."""
    assert res.truth is not None
    tr = res.truth
    t = tr.t[tr.phase == "moving"]
    seen = {}
    for s in ("upper", "lower"):
        r_gb_s = sim.sensor_frame(s, t)[2]
        mount = Rotation.from_quat(np.asarray(sim._mount[s])[[1, 2, 3, 0]]).as_matrix()
        static = mount @ sim.placements[s].strap if sim.placements else mount
        seen[s] = r_gb_s @ static.T
    c = sim.config
    elbow = seen["upper"] @ np.array([0.0, 0.0, -c.upper_length_m])
    wrist = elbow + seen["lower"] @ np.array([0.0, 0.0, -c.lower_length_m])
    truth = tr.at(t)
    e = np.linalg.norm(elbow - truth.elbow, axis=1) * 100
    w = np.linalg.norm(wrist - truth.wrist, axis=1) * 100
    return Errors(float(e.mean()), float(w.mean()), float(w.max()))


@dataclass
class GapStats:
    """3DArm aligned on a session with outages: wrist errors (cm) inside them and outside
    them and their first 2 s, and per outage the recovery ratio (see the module doc)."""

    in_gap_max: float
    outside_mean: float
    outside_max: float
    ratios: list[float]
    ends: list[float]  # the true end time (s) of the outage of each ratio


RECOVERY_S = 2.0


def gap_stats(sim: ArmSimulator, res: SimResult, t: np.ndarray, wrist: np.ndarray,
              t_ref: np.ndarray, wrist_ref: np.ndarray) -> GapStats:  # fmt: skip
    """``t``/``wrist``: the session with outages; ``t_ref``/``wrist_ref``: without them."""
    assert res.truth is not None
    clock = sim.clocks.get("upper")

    def err(tt: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t_true = tt - clock(tt) if clock is not None else tt
        truth = res.truth.at(t_true)  # type: ignore[union-attr]
        moving = (truth.phase == "moving") & (t_true <= res.truth.t[-1])  # type: ignore[union-attr]
        return t_true, np.linalg.norm(w - truth.wrist, axis=1) * 100, moving

    t_true, e, moving = err(t, wrist)
    tr_ref, e_ref, _ = err(t_ref, wrist_ref)
    gaps = sorted(g for o in sim.outages.values() for g in o.intervals(float(res.truth.t[-1])))
    in_gap = np.zeros(t_true.shape, dtype=bool)
    settling = np.zeros(t_true.shape, dtype=bool)
    for a, b in gaps:
        in_gap |= (t_true >= a) & (t_true < b)
        settling |= (t_true >= a) & (t_true < b + RECOVERY_S)
    outside = moving & ~settling
    ratios, ends = [], []
    for _, b in gaps:
        w = outside & (t_true >= b + RECOVERY_S) & (t_true < b + RECOVERY_S + 1.0)
        if w.sum() < 10:
            continue
        ref = np.interp(t_true[w], tr_ref, e_ref)
        ratios.append(float(e[w].mean() / ref.mean()))
        ends.append(b)
    sel = moving & in_gap
    return GapStats(
        float(e[sel].max()) if sel.any() else float("nan"),
        float(e[outside].mean()),
        float(e[outside].max()),
        ratios,
        ends,
    )


@dataclass
class RealisticRun:
    aligned: Errors
    reference: Errors
    floor: Errors
    swing: Errors | None  # None: the swing calibration refused
    swing_reason: str
    length_err_cm: tuple[float, float]
    gaps: GapStats | None = None  # conditions with outages


def imu_calibration_of(effects: tuple[str, ...], seed: int) -> dict[str, ImuCalibration]:
    """Both sensors calibrated from a simulated recording of the still poses with the same
    sensors (same seed: the same datasheet errors; the gyro offset is not taken from it)."""
    poses = SimConfig(
        movement=MovementSpec(kind="imu_poses"),
        seed=seed,
        realism=Realism(tuple(e for e in effects if e in CALIBRATION_EFFECTS)),
    )
    streams = simulate(poses).streams
    return {name: calibrate_imu(s) for name, s in streams.items()}


def swing_tracking(
    own: dict[str, SensorStream], cfg: SimConfig, effects: tuple[str, ...], imu_calibrated: set[str]
) -> tuple[SwingCalibrationResult, TrackerConfig | None]:
    """The swing calibration of ``own`` (accelerometers self-calibrated) and, when it is
    accepted, the tracker's setup as ``threedarm process --calibration swing`` makes it (the
    lengths found again on the self-calibrated gyros); None when refused."""
    # Sensors strapped as instructed in the realistic mode (a few cm from the joints).
    place = SENSOR_TO_JOINT_M if effects and "skin" in effects else 0.0
    cal = calibrate_swing(own, side=cfg.side, sensor_to_joint_m=place)
    if not cal.ok or cal.calibration is None:
        return cal, None
    c = cal.calibration
    tc = TrackerConfig(upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m,
                       side=cfg.side, calibration=c)  # fmt: skip
    again = swing_rerun(side=cfg.side, sensor_to_joint_m=place)
    return cal, tracking_setup(own, tc, imu_calibrated, swing_again=again).config


def realistic_run(effects: tuple[str, ...], seed: int, calibrated: bool = False) -> RealisticRun:
    cfg = realistic_config(effects, seed)
    sim = ArmSimulator(cfg)
    res = simulate(cfg)
    cals = imu_calibration_of(effects, seed) if calibrated else {}
    res = replace(res, streams=corrected_streams(res.streams, cals))
    # 3DArm tracks what `threedarm process` tracks: the accelerometers self-calibrated first
    # (the reference pipeline gets the readings as they are).
    own, _ = accel_corrected_streams(res.streams, set(cals))
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    tc = tracking_setup(own, TrackerConfig(**lengths, side=cfg.side), set(cals)).config
    out = process_session(own, tc)
    aligned = _errors(sim, res, out.t, out.elbow, out.wrist)
    gaps = None
    if "outages" in effects:
        # The same session without its outages (the samples are otherwise the same).
        # Tracked as the session itself is (self-calibrations, heading refinement).
        ref_res = simulate(realistic_config(tuple(e for e in effects if e != "outages"), seed))
        ref_raw = corrected_streams(ref_res.streams, cals)
        ref_streams, _ = accel_corrected_streams(ref_raw, set(cals))
        ref_cfg = tracking_setup(ref_streams, TrackerConfig(**lengths, side=cfg.side), set(cals))
        no_gap = process_session(ref_streams, ref_cfg.config)
        gaps = gap_stats(sim, res, out.t, out.wrist, no_gap.t, no_gap.wrist)
    ref = reference_track(res.streams, cfg.upper_length_m, cfg.lower_length_m)
    reference = _errors(sim, res, ref.t, ref.elbow, ref.wrist)
    cal, swing_tc = swing_tracking(own, cfg, effects, set(cals))
    swing: Errors | None = None
    length_err = (float("nan"), float("nan"))
    if swing_tc is not None:
        c = swing_tc.calibration
        assert c is not None
        o = process_session(own, swing_tc)
        swing = _errors(sim, res, o.t, o.elbow, o.wrist)
        length_err = (
            100 * abs(c.upper_length_m - cfg.upper_length_m),
            100 * abs(c.lower_length_m - cfg.lower_length_m),
        )
    return RealisticRun(aligned, reference, soft_tissue_floor(sim, res), swing, cal.reason,
                        length_err, gaps)  # fmt: skip


def _fmt(vals: list[float]) -> str:
    if not vals:
        return "n/a"
    return f"{np.mean(vals):.2f} ({np.max(vals):.2f})"


def realistic_table(seeds: int, first: int = 1) -> None:
    print(f"## Realistic mode: {seeds} seeds from {first}; elbow / wrist error, cm, over the "
          "free movement: mean over seeds (worst seed's mean); wrist max = largest error of any "
          "seed\n")  # fmt: skip
    print("| condition | 3DArm aligned elbow | wrist | wrist max | reference elbow | wrist "
          "| wrist max | 3DArm swing accepted | length err upper / lower | swing elbow | wrist "
          "| soft-tissue floor elbow / wrist |")  # fmt: skip
    print("|---" * 13 + "|")
    outage_rows = []
    for name, effects, calibrated in CONDITIONS:
        runs = [realistic_run(effects, seed, calibrated) for seed in range(first, first + seeds)]
        if all(r.gaps is not None for r in runs):
            outage_rows.append((name, [r.gaps for r in runs if r.gaps is not None]))
        ok = [r for r in runs if r.swing is not None]
        reasons = sorted({r.swing_reason.split(":")[0][:60] for r in runs if r.swing is None})
        row = [
            name,
            _fmt([r.aligned.elbow for r in runs]),
            _fmt([r.aligned.wrist for r in runs]),
            f"{max(r.aligned.wrist_max for r in runs):.1f}",
            _fmt([r.reference.elbow for r in runs]),
            _fmt([r.reference.wrist for r in runs]),
            f"{max(r.reference.wrist_max for r in runs):.1f}",
            f"{len(ok)}/{len(runs)}" + (f" (refused: {'; '.join(reasons)})" if reasons else ""),
            _fmt([r.length_err_cm[0] for r in ok]) + " / " + _fmt([r.length_err_cm[1] for r in ok]),
            _fmt([r.swing.elbow for r in ok if r.swing]),
            _fmt([r.swing.wrist for r in ok if r.swing]),
            f"{np.mean([r.floor.elbow for r in runs]):.2f} / "
            f"{np.mean([r.floor.wrist for r in runs]):.2f}",
        ]
        print("| " + " | ".join(row) + " |", flush=True)
    print()
    if outage_rows:
        outage_table(outage_rows)


def outage_table(rows: list[tuple[str, list[GapStats]]]) -> None:
    print(f"### Outages: 3DArm aligned wrist error, cm: mean over seeds (worst seed); "
          f"recovery {RECOVERY_S:.0f}-{RECOVERY_S + 1:.0f} s after each outage / the same "
          "session without outages\n")  # fmt: skip
    print("| condition | max inside outages | outside outages and their 2 s: mean | max "
          "| recovery ratio worst | median | outages within 2x |")  # fmt: skip
    print("|---" * 7 + "|")
    for name, stats in rows:
        ratios = [x for g in stats for x in g.ratios]
        within = sum(x <= 2.0 for x in ratios)
        row = [
            name,
            f"{max(g.in_gap_max for g in stats):.1f}",
            _fmt([g.outside_mean for g in stats]),
            f"{max(g.outside_max for g in stats):.1f}",
            f"{max(ratios):.1f}" if ratios else "n/a",
            f"{np.median(ratios):.2f}" if ratios else "n/a",
            f"{within}/{len(ratios)}",
        ]
        print("| " + " | ".join(row) + " |", flush=True)
    print()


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
    tc = TrackerConfig(upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m,
                       side=cfg.side, filter=name, ekf=params)  # fmt: skip
    own, _ = accel_corrected_streams(res.streams)  # aligned mode as `threedarm process` runs it
    out = process_session(own, tracking_setup(own, tc).config)
    truth = res.truth.at(out.t)
    sel = out.t >= out.t[0] + cfg.movement.still_s
    e = np.linalg.norm(out.elbow - truth.elbow, axis=1)[sel] * 100
    w = np.linalg.norm(out.wrist - truth.wrist, axis=1)[sel] * 100
    return e, w


def ideal_table(seeds: int, quick: bool, filters: list[str], wanted: list[str]) -> None:
    print(f"## Ideal mode: elbow / wrist error in cm after the still pose; {seeds} seeds; "
          "aligned sensors\n")  # fmt: skip
    print(f"{'case':<16}{'filter':<19}{'elbow mean':>11}{'std':>7}{'max':>7}"
          f"{'wrist mean':>12}{'std':>7}{'max':>7}")  # fmt: skip
    for name, base in cases(quick):
        if wanted and not any(name.startswith(w) for w in wanted):
            continue
        for filt in filters:
            stats = []
            for seed in range(1, seeds + 1):
                e, w = errors(replace(base, seed=seed), filt)
                stats.append((e.mean(), e.std(), e.max(), w.mean(), w.std(), w.max()))
            s = np.array(stats)
            print(f"{name:<16}{filt:<19}{s[:, 0].mean():>11.2f}{s[:, 1].mean():>7.2f}"
                  f"{s[:, 2].max():>7.2f}{s[:, 3].mean():>12.2f}{s[:, 4].mean():>7.2f}"
                  f"{s[:, 5].max():>7.2f}", flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="realistic seeds (default 10)")
    ap.add_argument("--first-seed", type=int, default=1, help="first realistic seed")
    ap.add_argument("--ideal-seeds", type=int, default=3, help="ideal seeds (default 3)")
    ap.add_argument("--quick", action="store_true", help="shorter long-session case")
    ap.add_argument("--filters", default=",".join(FILTERS), help="ideal table filters")
    ap.add_argument("--cases", default="", help="only ideal cases whose names start with these")
    ap.add_argument("--conditions", default="", help="only these realistic conditions")
    ap.add_argument("--skip-ideal", action="store_true")
    ap.add_argument("--skip-realistic", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if not args.skip_realistic:
        global CONDITIONS
        if args.conditions:
            keep = args.conditions.split(",")
            CONDITIONS = tuple(c for c in CONDITIONS if c[0] in keep)
        realistic_table(args.seeds, args.first_seed)
    if not args.skip_ideal:
        wanted = [c for c in args.cases.split(",") if c]
        ideal_table(args.ideal_seeds, args.quick, args.filters.split(","), wanted)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
