"""How far the swing calibration's sensor-to-segment rotations are from the true mounting,
on realistic simulated sessions (each effect alone, then all together), and what of that the
session itself decides.

    python benchmarks/bench_swing_mounting.py [--seeds 10]

The same sessions as ``bench_accuracy.py``'s realistic table (10 s still pose, the swing,
rest, 60 s of free movement; the accelerometers self-calibrated first, as
``threedarm process`` does). Per sensor, the truth is the mounting the free movement sees on
average: the mean over its samples of the true segment-to-sensor rotation (soft tissue makes
it vary). Printed, degrees, mean over seeds (worst seed):

* ``about long axis``: the rotation error about the segment's long axis (the heading of
  the sensor on its segment), of the swing's own calibration (set by the swing's axis of
  rotation) and of the one the tracker uses (``threedarm process --calibration swing``: the
  swing's, refined from the elbow's flexion axis when that refinement is accepted; the
  later steps, the gyro self-calibrations and the swing's lengths found again, leave the
  rotations as they are: the largest change they made is printed below the table);
* ``tilt``: the rest of the error (the long axis's direction, set by gravity in the still
  pose);
* ``skin during swing``: how far the true mounting during the swing is from its mean over
  the free movement (what a single swing cannot see past).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_accuracy import realistic_config, swing_tracking

from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.sim import EFFECTS, simulate

#: Each realistic effect alone, then all together (seeds 1..N, as ``bench_accuracy.py``).
CONDITIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("no effect", ()),
    *((e, (e,)) for e in EFFECTS),
    ("all together", EFFECTS),
)


def _rot(q_wxyz: np.ndarray) -> Rotation:
    """Rotations from quaternions (…, 4) in the project's w, x, y, z order."""
    q = np.asarray(q_wxyz, dtype=float)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])


def _mount_of(c: BodyCalibration, sensor: str) -> Rotation:
    """The calibration's sensor-to-segment rotation of ``sensor``."""
    return _rot(c.upper_sensor_to_segment if sensor == "upper" else c.lower_sensor_to_segment)


def run(effects: tuple[str, ...], seed: int) -> dict[str, float] | None:
    """One session's errors (deg), or None when the swing calibration refused."""
    cfg = realistic_config(effects, seed)
    res = simulate(cfg)
    tr = res.truth
    assert tr is not None
    own, _ = accel_corrected_streams(res.streams, set())
    cal, tc = swing_tracking(own, cfg, effects, set())
    if tc is None or cal.calibration is None:
        return None
    first, used = cal.calibration, tc.calibration
    assert used is not None
    moving, swing = tr.phase == "moving", tr.phase == "swing"
    refined = cal.elbow_axis is not None and cal.elbow_axis.ok
    own_cal = cal.swing_calibration if refined and cal.swing_calibration is not None else first
    out: dict[str, float] = {"refined": float(refined)}
    for s, seg_q in (("upper", tr.q_upper_gb), ("lower", tr.q_lower_gb)):
        # Sensor axes → segment axes, per sample.
        mount = _rot(seg_q).inv() * _rot(tr.sensor_gb(s))
        mean_moving = mount[moving].mean()
        err = (_mount_of(used, s) * mean_moving.inv()).as_rotvec(degrees=True)  # segment axes
        out[f"{s} long"] = abs(float(err[2]))  # z: the long axis (arm hanging: GB)
        out[f"{s} tilt"] = float(np.hypot(err[0], err[1]))
        own = (_mount_of(own_cal, s) * mean_moving.inv()).as_rotvec(degrees=True)
        out[f"{s} long own"] = abs(float(own[2]))
        out[f"{s} skin"] = float(np.degrees((mount[swing].mean() * mean_moving.inv()).magnitude()))
        later = _mount_of(used, s) * _mount_of(first, s).inv()
        out[f"{s} later"] = float(np.degrees(later.magnitude()))
    return out


def _fmt(v: list[float]) -> str:
    return f"{np.mean(v):.2f} ({np.max(v):.2f})" if v else "–"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N (default 10)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    keys = ("upper long own", "lower long own", "upper long", "lower long", "upper tilt",
            "lower tilt", "upper skin", "lower skin")  # fmt: skip
    print(
        "| condition | accepted | elbow refinement applied | about long axis, the swing's own: "
        "upper | lower | used: upper | lower | tilt: upper | lower | skin during swing: upper "
        "| lower |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    later = 0.0
    for name, effects in CONDITIONS:
        runs = [run(effects, seed) for seed in range(1, args.seeds + 1)]
        ok = [r for r in runs if r is not None]
        cells = [_fmt([r[k] for r in ok]) for k in keys]
        n_ref = sum(int(r["refined"]) for r in ok)
        row = f"| {name} | {len(ok)}/{len(runs)} | {n_ref}/{len(ok)} | " + " | ".join(cells)
        print(row + " |", flush=True)
        later = max([later] + [r[k] for r in ok for k in ("upper later", "lower later")])
    print(f"\nlargest change of a rotation after calibrate_swing: {later:.4f} deg")
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
