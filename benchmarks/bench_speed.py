"""Speed of ``threedarm process`` and ``threedarm metrics`` end to end (file reading
included) on a short and a long session, side by side with VQF's batch mode (C++) on the
same data, in the same run.

    python benchmarks/bench_speed.py [--hours 8] [--rate 50] [--short 60] [--short-rate 100]
                                     [--rounds 3] [--no-metrics] [--baseline-kernel OLD.py]
                                     [--baseline-tree OLD_CHECKOUT]

Prints one table: wall and CPU time (user + system, of the command's process), samples per
second (both sensors counted) and peak memory for each command, the stages of ``process``
in this process, and VQF's batch update of both sensors on the same session. The short
session's command is timed best of ``--rounds`` (its cost is mostly the interpreter, the
imports and loading the compiled kernels, so it also times that floor: Python with numpy
and numba imported and numba's first cached-kernel load, nothing of ours). The commands
run as an installed package does: with byte-compiled modules (``PYTHONDONTWRITEBYTECODE``
is cleared for them). The load average is printed: on a shared machine the wall times
grow with it, the CPU times much less.

``--baseline-kernel OLD.py`` also times the compiled EKF loop alone against another version
of it, in the same process and interleaved (best of several rounds each, so the machine's
load hits both alike), and prints the ratio; e.g. for the previous commit:
``git show HEAD~1:threedarm_gui/core/arm_ekf.py > /tmp/old_arm_ekf.py``.

``--baseline-tree OLD_CHECKOUT`` also runs the long session's ``process`` and ``metrics``
and the short session's ``process`` from another checkout of the package (e.g. ``git
worktree add /tmp/old HEAD~3``), each right after the current one on the same file, printed
as ``(baseline)`` rows, and checks that both give the same ``metrics --json`` output and
``process`` CSV byte for byte. The
8-hour 100 Hz figures: ``--hours 8 --rate 100 --short 0``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from threedarm_gui.core.segment_lengths import DEFAULT_LOWER_LENGTH_M, DEFAULT_UPPER_LENGTH_M

ROUNDS = 5
ENTRY = "from threedarm_gui.cli.main import main; raise SystemExit(main())"
#: Python, numpy and numba started and numba's kernel registry loaded (what the first
#: cached-kernel load does): the floor of any command that runs a compiled kernel.
FLOOR = (
    "import numpy, numba; from numba.core.registry import cpu_target; "
    "cpu_target.target_context.refresh()"
)


#: Prepended to a child's code: at exit it prints its peak RSS from ``/proc/self/status``
#: (``VmHWM``, this program's alone; ``ru_maxrss`` would include the benchmark's own memory,
#: which Linux carries over from the fork into the child's figure).
PEAK = (
    "import atexit, sys\n"
    "def _peak():\n"
    "    try:\n"
    "        for line in open('/proc/self/status'):\n"
    "            if line.startswith('VmHWM:'):\n"
    "                print('PEAK_KB', line.split()[1], file=sys.stderr)\n"
    "    except OSError:\n"
    "        pass\n"
    "atexit.register(_peak)\n"
)


def run_child(
    code: str, *args: str, tree: Path | None = None, stdout: Path | None = None
) -> tuple[float, float, float | None]:
    """Run ``python -c code args``: (wall s, CPU s of the child, its peak RSS in MB or None
    where ``/proc`` is missing). ``tree``: import the package from that checkout instead;
    ``stdout``: keep the child's output in that file."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    cwd = None
    if tree is not None:  # (run from there too: ``-c`` puts the working directory first)
        cwd = env["PYTHONPATH"] = str(tree.resolve())
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", PEAK + code, *args]
    out = open(stdout, "wb") if stdout is not None else subprocess.DEVNULL
    try:
        proc = subprocess.Popen(
            cmd, env=env, cwd=cwd, stdout=out, stderr=subprocess.PIPE, text=True
        )
        assert proc.stderr is not None
        err = proc.stderr.read()
    finally:
        if stdout is not None:
            out.close()  # type: ignore[union-attr]
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args) or code} failed ({proc.returncode}):\n{err[-2000:]}")
    peaks = [int(line.split()[1]) for line in err.splitlines() if line.startswith("PEAK_KB ")]
    return wall, usage.ru_utime + usage.ru_stime, peaks[-1] / 1024.0 if peaks else None


def best_of(
    rounds: int, code: str, *args: str, tree: Path | None = None
) -> tuple[float, float, float | None]:
    runs = [run_child(code, *args, tree=tree) for _ in range(rounds)]
    peaks = [r[2] for r in runs if r[2] is not None]
    return min(r[0] for r in runs), min(r[1] for r in runs), max(peaks) if peaks else None


def vqf_both(streams: dict, rate: float) -> float:
    """Seconds of VQF's ``updateBatch`` over every stream."""
    import vqf

    t0 = time.perf_counter()
    for st in streams.values():
        f = vqf.VQF(1.0 / rate)
        f.updateBatch(
            np.ascontiguousarray(st.gyr), np.ascontiguousarray(st.acc),
            np.ascontiguousarray(st.mag),
        )  # fmt: skip
    return time.perf_counter() - t0


def make_session(path: Path, hours: float, rate: float) -> int:
    from threedarm_gui.sim import MovementSpec, SimConfig, simulate
    from threedarm_gui.storage import write_session
    from threedarm_gui.storage.session_reader import Session
    from threedarm_gui.storage.sidecar import FORMAT, write_sidecar

    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=hours * 3600.0, rate_hz=rate, seed=1
    )
    res = simulate(cfg, with_truth=False)
    session = Session(
        path=path, streams=res.streams, meta={}, warnings=[], skipped=None, columns=()
    )  # type: ignore[arg-type]
    write_session(path, session)
    write_sidecar(path, {"format": FORMAT, "side": "right",
                         "upper_length_m": DEFAULT_UPPER_LENGTH_M,
                         "lower_length_m": DEFAULT_LOWER_LENGTH_M})  # fmt: skip
    return sum(len(s) for s in res.streams.values())


def load_kernel(path: Path) -> object:
    """Import an ``arm_ekf.py`` from ``path`` as its own module (beside the current one)."""
    # Named after the file: numba's on-disk cache for that file remembers the module name.
    name = path.stem
    if name in sys.modules:
        raise SystemExit(f"{path}: rename the file, {name!r} is an imported module")
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def time_kernels(streams: dict, kernels: dict[str, object]) -> dict[str, float]:
    """Best-of-ROUNDS wall time (s) of each kernel's ``ekf_run`` over the whole session,
    interleaved; also checks that the kernels agree on the output."""
    from threedarm_gui.core.pipeline import pair_streams
    from threedarm_gui.core.still_pose import align_from_still_pose

    ps = pair_streams(streams["upper"], streams["lower"])
    calib = align_from_still_pose(
        streams, upper_length_m=DEFAULT_UPPER_LENGTH_M, lower_length_m=DEFAULT_LOWER_LENGTH_M
    )
    c = np.ascontiguousarray
    data = [c(a) for a in (ps.t, ps.acc_u, ps.gyr_u, ps.mag_u, ps.acc_l, ps.gyr_l, ps.mag_l)]
    best = {name: float("inf") for name in kernels}
    outs: dict[str, np.ndarray] = {}
    for _ in range(ROUNDS):
        for name, k in kernels.items():
            n_state = getattr(k, "N_STATE", 8)
            x, p = np.zeros(n_state), np.zeros((n_state, n_state))
            aux = np.zeros(k.N_AUX_TOTAL)  # type: ignore[attr-defined]
            out = np.empty((len(ps.t), 8))
            cal = k.calibration_vector(calib)  # type: ignore[attr-defined]
            par = k.ArmEkfParams().vector(50.0)  # type: ignore[attr-defined]
            extra = []  # later kernels also write per-sample flags, then variances
            argc = k.ekf_run.py_func.__code__.co_argcount  # type: ignore[attr-defined]
            if argc > 14:
                extra.append(np.zeros(len(ps.t)))
            if argc > 15:
                extra.append(np.zeros((0, 2), dtype=np.float32))
            if argc > 16:
                extra.append(0)
            t0 = time.perf_counter()
            k.ekf_run(x, p, aux, *data, cal, par, float("nan"), out, *extra)  # type: ignore[attr-defined]
            best[name] = min(best[name], time.perf_counter() - t0)
            outs[name] = out
    ref = next(iter(outs.values()))
    for name, out in outs.items():
        print(f"{name}: max |difference| of the states from the first kernel "
              f"{float(np.max(np.abs(out - ref))):.3g}")  # fmt: skip
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--short", type=float, default=60.0, metavar="S",
                    help="length of the short session, s (0: none)")  # fmt: skip
    ap.add_argument("--short-rate", type=float, default=100.0, metavar="HZ",
                    help="its rate (default: the simulator's, 100 Hz)")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=3, help="best of, for the short session")
    ap.add_argument("--no-metrics", action="store_true", help="skip threedarm metrics")
    ap.add_argument("--baseline-kernel", type=Path, metavar="OLD.py",
                    help="another arm_ekf.py to time the EKF loop against")  # fmt: skip
    ap.add_argument("--baseline-tree", type=Path, metavar="DIR",
                    help="another checkout: its commands beside ours")  # fmt: skip
    args = ap.parse_args()
    from threedarm_gui.storage import read_session

    load0 = os.getloadavg()
    # (name, wall s, CPU s or None, peak MB or None, samples, VQF wall s of that session)
    rows: list[tuple[str, float, float | None, float | None, int, float]] = []
    with tempfile.TemporaryDirectory() as d:
        if args.short > 0:
            short = Path(d) / "short.csv"
            n_short = make_session(short, args.short / 3600.0, args.short_rate)
            out = str(Path(d) / "short_out.csv")
            run_child(ENTRY, "process", str(short), "-o", out)  # warm-up: caches compile
            t_vqf_s = vqf_both(read_session(short).streams, args.short_rate)
            label = f"{args.short:g} s"
            w, c, m = best_of(args.rounds, FLOOR)
            rows.append((f"{label}: python + numpy + numba floor", w, c, m, n_short, t_vqf_s))
            w, c, m = best_of(args.rounds, ENTRY, "process", str(short), "-o", out)
            rows.append((f"{label}: threedarm process", w, c, m, n_short, t_vqf_s))
            if args.baseline_tree is not None:
                old = str(Path(d) / "short_old.csv")
                run_child(ENTRY, "process", str(short), "-o", old, tree=args.baseline_tree)
                w, c, m = best_of(
                    args.rounds, ENTRY, "process", str(short), "-o", old, tree=args.baseline_tree
                )
                rows.append((f"{label}: threedarm process (baseline)", w, c, m, n_short, t_vqf_s))
                same = Path(out).read_bytes() == Path(old).read_bytes()
                print(f"{label} process CSV identical to the baseline's: {same}")
            rows.append((f"{label}: VQF updateBatch, both sensors", t_vqf_s, None, None,
                         n_short, t_vqf_s))  # fmt: skip
        src = Path(d) / "long.csv"
        t0 = time.perf_counter()
        n = make_session(src, args.hours, args.rate)
        mb = src.stat().st_size / 1e6
        made = time.perf_counter() - t0
        print(f"session: {args.hours:g} h, 2 sensors at {args.rate:g} Hz, {n} samples, "
              f"{mb:.0f} MB (made in {made:.0f} s)")  # fmt: skip
        out = str(Path(d) / "out.csv")
        label = f"{args.hours:g} h"
        trees: list[tuple[str, Path | None]] = [("", None)]
        if args.baseline_tree is not None:
            trees.append((" (baseline)", args.baseline_tree))
            where = Path(d) / "where.txt"
            for _, tree in trees:
                run_child("import threedarm_gui; print(threedarm_gui.__file__)", tree=tree,
                          stdout=where)  # fmt: skip
                print(f"package imported from {where.read_text().strip()}")
        for _, tree in trees:  # warm-up: numba caches compile
            run_child(ENTRY, "process", str(src), "-o", out, tree=tree)
        long_rows: list[tuple[str, float, float | None, float | None]] = []
        for suffix, tree in trees:
            o = str(Path(d) / f"out{len(long_rows)}.csv")
            w, c, m = run_child(ENTRY, "process", str(src), "-o", o, tree=tree)
            long_rows.append((f"{label}: threedarm process{suffix}", w, c, m))
        if not args.no_metrics:
            for k, (suffix, tree) in enumerate(trees):
                js = Path(d) / f"metrics{k}.json"
                w, c, m = run_child(ENTRY, "metrics", str(src), "--json", tree=tree, stdout=js)
                long_rows.append((f"{label}: threedarm metrics{suffix}", w, c, m))
        if args.baseline_tree is not None:
            same = [Path(d, "out0.csv").read_bytes() == Path(d, "out1.csv").read_bytes()]
            if not args.no_metrics:
                same.append(
                    Path(d, "metrics0.json").read_bytes() == Path(d, "metrics1.json").read_bytes()
                )
            print(f"outputs identical to the baseline's (process CSV, metrics JSON): {same}")

        from threedarm_gui.core.pipeline import TrackerConfig, process_session

        t0 = time.perf_counter()
        s = read_session(src)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        process_session(s.streams, TrackerConfig())
        t_track = time.perf_counter() - t0
        t_vqf = vqf_both(s.streams, args.rate)
        long_rows += [
            ("  read + validate session (in process)", t_read, None, None),
            ("  constrained EKF + kinematics (in process)", t_track, None, None),
            (f"{label}: VQF 2.1.2 updateBatch, both sensors", t_vqf, None, None),
        ]
        if args.baseline_kernel is not None:
            from threedarm_gui.core import arm_ekf

            best = time_kernels(
                s.streams, {"baseline": load_kernel(args.baseline_kernel), "current": arm_ekf}
            )
            long_rows += [
                (f"EKF loop alone, baseline (best of {ROUNDS})", best["baseline"], None, None),
                (f"EKF loop alone, current (best of {ROUNDS})", best["current"], None, None),
            ]
        rows += [(name, w, c, m, n, t_vqf) for name, w, c, m in long_rows]
    load1 = os.getloadavg()
    print(f"load average (1 min) {load0[0]:.1f} before, {load1[0]:.1f} after; "
          f"{os.cpu_count()} CPUs")  # fmt: skip
    head = f"{'what':<50}{'wall s':>8}{'CPU s':>8}{'samples/s':>12}{'peak MB':>9}{'x VQF':>7}"
    print(head)
    for name, wall, cpu_s, peak_mb, count, t_v in rows:
        cpu = f"{cpu_s:8.2f}" if cpu_s is not None else f"{'':8}"
        peak = f"{peak_mb:9.0f}" if peak_mb is not None else f"{'':9}"
        print(f"{name:<50}{wall:8.2f}{cpu}{count / wall:12.0f}{peak}{wall / t_v:7.1f}")
    if args.baseline_kernel is not None:
        kernel = {name: w for name, w, *_ in rows if name.startswith("EKF loop alone")}
        base, cur = kernel.values()
        print(f"EKF loop, current / baseline time: {cur / base:.3f}")


if __name__ == "__main__":
    main()
