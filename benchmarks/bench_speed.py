"""Speed of ``threedarm process`` end to end (file reading included) on a long session,
side by side with VQF's batch mode (C++) on the same data, in the same run.

    python benchmarks/bench_speed.py [--hours 8] [--rate 50]

Prints one table: wall time and samples per second (both sensors counted) for the whole
command and for its stages, and VQF's batch update of both sensors for comparison.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def make_session(path: Path, hours: float, rate: float) -> int:
    from threedarm_gui.sim import MovementSpec, SimConfig, simulate
    from threedarm_gui.storage import write_session
    from threedarm_gui.storage.session_reader import Session
    from threedarm_gui.storage.sidecar import write_sidecar

    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=hours * 3600.0, rate_hz=rate, seed=1
    )
    res = simulate(cfg, with_truth=False)
    session = Session(
        path=path, streams=res.streams, meta={}, warnings=[], skipped=None, columns=()
    )  # type: ignore[arg-type]
    write_session(path, session)
    write_sidecar(path, {"format": "threedarm-session/1", "side": "right",
                         "upper_length_m": 0.30, "lower_length_m": 0.35})  # fmt: skip
    return sum(len(s) for s in res.streams.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--rate", type=float, default=50.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "long.csv"
        t0 = time.perf_counter()
        n = make_session(src, args.hours, args.rate)
        mb = src.stat().st_size / 1e6
        made = time.perf_counter() - t0
        print(f"session: {args.hours:g} h, 2 sensors at {args.rate:g} Hz, {n} samples, "
              f"{mb:.0f} MB (made in {made:.0f} s)")  # fmt: skip
        entry = "from threedarm_gui.cli.main import main; raise SystemExit(main())"
        cmd = [sys.executable, "-c", entry, "process", str(src), "-o", str(Path(d) / "out.csv")]
        subprocess.run(cmd, check=True)  # warm-up: numba caches compile here
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        t_cli = time.perf_counter() - t0

        from threedarm_gui.core.pipeline import TrackerConfig, process_session
        from threedarm_gui.storage import read_session

        t0 = time.perf_counter()
        s = read_session(src)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        process_session(s.streams, TrackerConfig())
        t_track = time.perf_counter() - t0

        import vqf

        t0 = time.perf_counter()
        for st in s.streams.values():
            f = vqf.VQF(1.0 / args.rate)
            f.updateBatch(
                np.ascontiguousarray(st.gyr),
                np.ascontiguousarray(st.acc),
                np.ascontiguousarray(st.mag),
            )
        t_vqf = time.perf_counter() - t0
    rows = [
        ("threedarm process (read, track, write)", t_cli),
        ("  read + validate session", t_read),
        ("  constrained EKF + kinematics", t_track),
        ("VQF 2.1.2 updateBatch, both sensors", t_vqf),
    ]
    print(f"{'what':<42}{'s':>8}{'samples/s':>14}{'ratio to VQF':>14}")
    for name, t in rows:
        print(f"{name:<42}{t:>8.2f}{n / t:>14.0f}{t / t_vqf:>14.2f}")


if __name__ == "__main__":
    main()
