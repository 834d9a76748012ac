"""Speed of ``threedarm batch`` with 1 and with 2 parallel jobs on a simulated study.

    python benchmarks/bench_batch.py [--sessions 40] [--hours 1] [--rate 100] [--distinct 4]

Makes ``--distinct`` simulated sessions of free movement (different seeds) and copies them
to ``--sessions`` files in a two-level folder tree (the work per file is the same as for
distinct files: nothing is cached by content), then runs the command as a user does, from
scratch each time (a fresh output folder), with ``--jobs 1`` and ``--jobs 2``. Prints one
table: wall time, time per session and the speed-up. The numba caches are filled first.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENTRY = "from threedarm_gui.cli.main import main; raise SystemExit(main())"


def threedarm(*args: str) -> tuple[float, float]:
    """Run the command; its wall time and the CPU time (user + system, s) of it and all
    its child processes (the batch's workers)."""
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", ENTRY, *args], capture_output=True, text=True,
                       check=False)  # fmt: skip
    took = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"threedarm {' '.join(args)} failed:\n{r.stderr[-2000:]}")
    return took, (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)


def make_study(root: Path, sessions: int, distinct: int, hours: float, rate: float) -> int:
    sources = []
    for k in range(min(distinct, sessions)):
        p = root / "sources" / f"seed{k}.csv"
        p.parent.mkdir(parents=True, exist_ok=True)
        threedarm("simulate", "--movement", "free", "--duration", str(hours * 3600.0),
                  "--rate", str(rate), "--seed", str(k + 1), "-o", str(p))  # fmt: skip
        sources.append(p)
    study = root / "study"
    for i in range(sessions):
        src = sources[i % len(sources)]
        dst = study / f"site{i % 4}" / f"W{i:03d}.csv"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        shutil.copyfile(src.with_suffix(".json"), dst.with_suffix(".json"))
    return sum(p.stat().st_size for p in study.rglob("*.csv"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=40)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--distinct", type=int, default=4)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        t0 = time.perf_counter()
        size = make_study(root, args.sessions, args.distinct, args.hours, args.rate)
        print(f"study: {args.sessions} sessions of {args.hours:g} h, 2 sensors at "
              f"{args.rate:g} Hz, {size / 1e9:.2f} GB (made in {time.perf_counter() - t0:.0f} s)"
              f"; {os.cpu_count()} CPUs")  # fmt: skip
        # Fill the numba caches (a first run compiles).
        threedarm("batch", str(root / "sources"), "-o", str(root / "warm"), "--jobs", "1",
                  "--quiet")  # fmt: skip
        times, cpu, loads = {}, {}, {}
        for jobs in (1, 2):
            loads[jobs] = os.getloadavg()[0]  # other work on the machine skews the figures
            times[jobs], cpu[jobs] = threedarm(
                "batch", str(root / "study"), "-o", str(root / f"out{jobs}"), "--jobs",
                str(jobs), "--quiet",
            )  # fmt: skip
        # CPU / wall: how many cores the run kept busy on average (--jobs 1 is more than 1:
        # its reader parses a large file in two threads).
        print(f"{'jobs':>4}  {'wall s':>8}  {'s/session':>9}  {'speed-up':>8}  {'CPU s':>7}  "
              f"{'cores used':>10}  {'load before':>11}")  # fmt: skip
        for jobs, t in times.items():
            print(f"{jobs:>4}  {t:8.1f}  {t / args.sessions:9.2f}  {times[1] / t:8.2f}x"
                  f"  {cpu[jobs]:7.1f}  {cpu[jobs] / t:10.2f}  {loads[jobs]:11.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
