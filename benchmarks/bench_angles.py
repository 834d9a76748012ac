"""Joint-angle errors of the tracker on simulated sessions, per angle and movement.

    python benchmarks/bench_angles.py [--seeds 2] [--side right] [--modes ideal,default,...]
    python benchmarks/bench_angles.py --profile-session NAME.csv   # time per stage, memory

Sensors aligned, ``threedarm process``'s default tracker (constrained EKF, aligned
calibration from the 10 s still pose). Errors in degrees over the samples after the still
pose: mean of |error|, RMS and max of |error|, pooled over seeds.

Time base: the upper sensor's clock, as in ``bench_accuracy`` (the truth is taken at the
true instant of each output time; the forearm's clock offset from it stays in the errors).
Truth: the ISB angles and the inclination come from ``sim.isb_truth`` (elbow chain angles
and the true elbow position; plane and axial rotation are left out below 20° elevation,
near their gimbal lock); the clinical planar angles are the same functions applied to
the true segment orientations (their convention, including the holds at their gimbal
lock, is then identical), flexion left out where the arm points sideways (|cos abduction|
< 0.1). Where estimate and truth pick the two different but equivalent clinical solutions
(they switch near where both are equally small, one sample apart), the estimate is
compared with the truth's other solution; the share of such samples is printed.

Modes: ``ideal`` (noise-free sensors), ``default`` (the simulator's MPU-9250-like noise,
biases and hard iron) ``realistic`` (``sim.realistic`` with every effect but the BLE outages:
sensors on the skin off the joints, strap errors, soft tissue, datasheet IMU errors, clock
errors, a magnetic dipole; the mounting is then only nominally aligned) and ``outages``
(the BLE outages alone, shown apart because the tracker does not yet recover from them);
``real-cal``: ``realistic`` with both sensors corrected by ``threedarm imu-calibrate``'s fit
from a simulated recording of the ``imu_poses`` with the same sensors.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.imu_calibration import calibrate_imu
from threedarm_gui.core.joint_angles import ANGLE_COLUMNS, joint_angles
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import EFFECTS, MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.sim.isb_truth import isb_truth
from threedarm_gui.sim.simulate import ArmSimulator
from threedarm_gui.storage.imu_calibration_file import corrected_streams

Array = NDArray[np.float64]
MOVEMENTS = (("protocol", None), ("free", 70.0), ("flexpron", 70.0))
#: The six ISB angles: the first six ANGLES.csv columns, without ``_deg``.
ISB = tuple(c.removesuffix("_deg") for c in ANGLE_COLUMNS[:6])
#: Plane and axial rotation are compared where the true elevation is at least this (deg):
#: 10° above where ``core.joint_angles`` starts holding the plane, so that estimate and
#: truth crossing the threshold a moment apart are not counted as a 90° error.
AWAY_FROM_LOCK_DEG = 20.0
REALISTIC = Realism(tuple(e for e in EFFECTS if e != "outages"))
#: Mode → sensor model, realistic effects, whether the sensors are calibrated first
#: (``threedarm imu-calibrate`` on a simulated recording of the poses with the same sensors).
MODES = {
    "ideal": (SensorModel.ideal, Realism(), False),
    "default": (SensorModel, Realism(), False),
    "realistic": (SensorModel, REALISTIC, False),
    "real-cal": (SensorModel, REALISTIC, True),
    "outages": (SensorModel, Realism(("outages",)), False),
}


def errors_of(
    kind: str, duration: float | None, seed: int, side: str, mode: str
) -> dict[str, Array]:
    cfg = SimConfig(
        movement=MovementSpec(kind=kind),
        duration_s=duration,
        seed=seed,
        side=side,
        sensors=MODES[mode][0](),
        realism=MODES[mode][1],
    )
    sim = simulate(cfg)
    assert sim.truth is not None
    streams = sim.streams
    cals = {}
    if MODES[mode][2]:
        poses = replace(cfg, movement=MovementSpec(kind="imu_poses"), duration_s=None,
                        realism=Realism(("imu",)))  # fmt: skip
        cals = {n: calibrate_imu(s) for n, s in simulate(poses).streams.items()}
        streams = corrected_streams(streams, cals)
    # As `threedarm angles` tracks: accelerometers self-calibrated, the aligned mounting,
    # headings refined from the elbow, gyros self-calibrated.
    streams, _ = accel_corrected_streams(streams, set(cals))
    tc = tracking_setup(streams, TrackerConfig(side=side), set(cals)).config
    res = process_session(streams, tc)
    # The session's time base is the upper sensor's clock (as in bench_accuracy): its own
    # latency against true time is in no data and changes no angle, range or exposure, so
    # the truth is taken at the true instant of each output time; the forearm sensor's
    # offset from the upper one stays in the comparison (the tracker must find it).
    clock = ArmSimulator(cfg).clocks.get("upper")
    tr = sim.truth.at(res.t - clock(res.t) if clock is not None else res.t)
    est = joint_angles(res.q_upper, res.q_lower, side).as_dict()
    ref = isb_truth(tr, side, lock_deg=AWAY_FROM_LOCK_DEG)
    planar_ref = joint_angles(tr.q_upper_gb, tr.q_lower_gb, side).as_dict()
    after = res.t > 10.0
    sideways = np.abs(np.cos(np.radians(planar_ref["shoulder_abduction"]))) < 0.1
    out: dict[str, Array] = {}
    # The clinical pair has two equivalent solutions (f, a) and (f ± 180°, 180° − a); near
    # where both are equally small, estimate and truth may switch a sample apart. Such
    # samples are compared with the truth's other solution and counted.
    other = _wrap(planar_ref["shoulder_flexion"] + 180.0 - est["shoulder_flexion"])
    flipped = after & ~sideways & (np.abs(other) < 90.0)
    planar_ref["shoulder_flexion"] = np.where(
        flipped, _wrap(planar_ref["shoulder_flexion"] + 180.0), planar_ref["shoulder_flexion"]
    )
    planar_ref["shoulder_abduction"] = np.where(
        flipped, _wrap(180.0 - planar_ref["shoulder_abduction"]), planar_ref["shoulder_abduction"]
    )
    out["_flipped"] = np.array([np.count_nonzero(flipped), np.count_nonzero(after)], float)
    for col in ANGLE_COLUMNS:
        name = col.removesuffix("_deg")
        if name in ISB:
            truth = getattr(ref, name)
        elif name == "upper_arm_inclination":
            truth = ref.shoulder_elevation
        else:
            truth = planar_ref[name]
        ok = after & np.isfinite(truth)
        if name == "shoulder_flexion":
            ok &= ~sideways
        out[name] = np.abs(_wrap(est[name][ok] - truth[ok]))
    return out


def _wrap(x: Array) -> Array:
    out: Array = (x + 180.0) % 360.0 - 180.0
    return out


def profile_session(path: str) -> None:
    """Wall and CPU time per stage of ``threedarm metrics`` on ``path``, and the peak memory."""
    import resource

    from threedarm_gui.core.session_metrics import session_metrics
    from threedarm_gui.storage import read_session

    w0, c0 = time.perf_counter(), time.process_time()

    def lap(stage: str) -> None:
        nonlocal w0, c0
        w, c = time.perf_counter(), time.process_time()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        print(f"{stage:8s} wall {w - w0:6.1f} s  cpu {c - c0:6.1f} s  peak memory {peak:6.0f} MB")
        w0, c0 = w, c

    from threedarm_gui.core.tracking_setup import tracking_setup

    session = read_session(path)
    lap("read")
    side = str(session.meta.get("side", "right"))
    # The corrected readings replace the raw ones, as in the commands.
    session = replace(session, streams=accel_corrected_streams(session.streams)[0])
    cfg = tracking_setup(session.streams, TrackerConfig(side=side)).config
    lap("refine")  # accelerometers and gyros self-calibrated, refined, as the commands do
    res = process_session(session.streams, cfg)
    lap("track")
    del session  # as the commands do before the angles
    a = joint_angles(res.q_upper, res.q_lower, side)
    lap("angles")
    session_metrics(res.t, a, res.t >= res.t[0] + 10.0, side=side)
    lap("metrics")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--side", choices=("right", "left"), default="right")
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated: " + ", ".join(MODES))
    ap.add_argument(
        "--profile-session",
        metavar="CSV",
        help="instead: time each stage of the metrics on this session file",
    )
    args = ap.parse_args()
    if args.profile_session:
        profile_session(args.profile_session)
        return
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    start = time.perf_counter()
    print(f"side {args.side}, {args.seeds} seed(s), sensors aligned; errors in deg")
    print(f"{'mode':8s} {'movement':9s} {'angle':24s} {'mean':>6s} {'rms':>6s} {'max':>6s}")
    for mode in modes:
        for kind, duration in MOVEMENTS:
            pooled: dict[str, list[Array]] = {}
            for seed in range(args.seeds):
                for k, v in errors_of(kind, duration, seed, args.side, mode).items():
                    pooled.setdefault(k, []).append(v)
            flips = np.sum(pooled.pop("_flipped"), axis=0)
            for name, parts in pooled.items():
                e = np.concatenate(parts)
                if e.size == 0:
                    print(f"{mode:8s} {kind:9s} {name:24s} {'-':>6s} {'-':>6s} {'-':>6s}")
                    continue
                rms = float(np.sqrt(np.mean(e**2)))
                print(
                    f"{mode:8s} {kind:9s} {name:24s} {np.mean(e):6.2f} {rms:6.2f} {np.max(e):6.2f}"
                )
            print(
                f"{'':8s} {kind:9s} (clinical pair on the other solution than the truth's: "
                f"{100.0 * flips[0] / max(flips[1], 1.0):.2f} % of samples)"
            )
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
