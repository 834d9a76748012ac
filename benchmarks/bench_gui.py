"""GUI benchmark: two simulated sensors at 100 Hz, the main window at 1280×800 under Xvfb.

Phase 1 (real time, ``--seconds``): GL frames/s with every plot visible, sample-to-screen
latency p50/p95 (from the moment a sample reaches the app's sink to the end of the GL paint
that first shows a pose computed from it), CPU % of the whole process (all threads; 100 % =
one core), resident memory.
Phase 2 (accelerated, ``--accel-minutes`` of session time at ``--time-scale``): resident
memory sampled along the run, to show it stays flat (ring buffers of fixed size).

    python benchmarks/bench_gui.py                      # starts its own Xvfb if needed
    python benchmarks/bench_gui.py --seconds 30 --accel-minutes 30 --time-scale 6

Prints a table (markdown). Needs a display or PyVirtualDisplay + Xvfb, and psutil.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def percentile(xs: list[float], p: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = min(len(s) - 1, max(0, round(p / 100 * (len(s) - 1))))
    return s[k]


async def measure(window: Any, proc: Any, seconds: float) -> dict[str, float]:
    view = window.arm_view
    await asyncio.sleep(1.0)  # settle
    view.latencies_s.clear()
    frames0, samples0 = view.paint_count, window.live.queue.put_count
    proc.cpu_percent(None)
    t0 = time.perf_counter()
    await asyncio.sleep(seconds)
    dt = time.perf_counter() - t0
    cpu = proc.cpu_percent(None)
    lat = [x * 1000 for x in view.latencies_s]
    return {
        "fps": (view.paint_count - frames0) / dt,
        "lat_p50_ms": percentile(lat, 50),
        "lat_p95_ms": percentile(lat, 95),
        "cpu_pct": cpu,
        "rss_mb": proc.memory_info().rss / 1e6,
        "samples_per_s": (window.live.queue.put_count - samples0) / dt,
        "dropped": float(window.live.queue.dropped),
    }


async def accelerated(window: Any, proc: Any, minutes: float) -> list[tuple[float, float]]:
    """(session minutes, RSS MB) along an accelerated run of ``minutes`` session minutes."""
    arm = window.sim_arm
    points: list[tuple[float, float]] = []
    t_start = arm.session_time_s
    next_mark = 0.0
    while (arm.session_time_s - t_start) < minutes * 60:
        m = (arm.session_time_s - t_start) / 60
        if m >= next_mark:
            points.append((m, proc.memory_info().rss / 1e6))
            next_mark += max(minutes / 15, 0.5)
        await asyncio.sleep(0.5)
    points.append(((arm.session_time_s - t_start) / 60, proc.memory_info().rss / 1e6))
    return points


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="real-time phase length (s)")
    ap.add_argument("--accel-minutes", type=float, default=30.0, help="session minutes (phase 2)")
    ap.add_argument("--time-scale", type=float, default=6.0, help="phase 2 speed-up")
    ap.add_argument("--repaint-hz", type=float, default=40.0)
    args = ap.parse_args()

    import psutil
    from headless_app import leave, open_app, run

    headless = open_app("bench_gui", repaint_hz=args.repaint_hz)
    window = headless.window
    proc = psutil.Process()

    async def measure_all() -> tuple[
        dict[str, float], list[tuple[float, float]], dict[str, float], str
    ]:
        await window.connect_simulated("free")
        while window.live.worker.phase != "tracking":
            await asyncio.sleep(0.1)
        live = await measure(window, proc, args.seconds)
        window.sim_arm.time_scale = args.time_scale  # the session clock speeds up
        mem = await accelerated(window, proc, args.accel_minutes)
        fast = await measure(window, proc, 5.0)
        await window.shutdown()
        return live, mem, fast, f"{window.width()}×{window.height()}"

    live, mem, fast, geo = run(headless, measure_all)
    print(f"## GUI benchmark: 2 simulated sensors × 100 Hz, window {geo}, Xvfb + llvmpipe\n")
    print("| measure | real time | target |")
    print("|---|---|---|")
    print(f"| display frames/s (all plots visible) | {live['fps']:.1f} | ≥ 30 |")
    print(f"| sample-to-screen latency p50 | {live['lat_p50_ms']:.0f} ms | |")
    print(f"| sample-to-screen latency p95 | {live['lat_p95_ms']:.0f} ms | ≤ 60 ms |")
    print(f"| CPU (whole process, 100 % = 1 core) | {live['cpu_pct']:.0f} % | < 100 % |")
    print(f"| samples/s into the app | {live['samples_per_s']:.0f} | 200 |")
    print(f"| resident memory | {live['rss_mb']:.0f} MB | |")
    rss = [r for _, r in mem]
    first_half = statistics.mean(rss[: max(len(rss) // 2, 1)])
    second_half = statistics.mean(rss[len(rss) // 2 :])
    print(
        f"\nAccelerated run: {mem[-1][0]:.1f} session minutes at {args.time_scale:g}× "
        f"(display queue dropped {fast['dropped']:.0f} samples; recording never drops)\n"
    )
    print("| session min | RSS MB |")
    print("|---|---|")
    for m, r in mem:
        print(f"| {m:.1f} | {r:.0f} |")
    print(
        f"\nRSS first half mean {first_half:.0f} MB, second half mean {second_half:.0f} MB, "
        f"max {max(rss):.0f} MB; at {args.time_scale:g}×: {fast['fps']:.1f} frames/s, "
        f"CPU {fast['cpu_pct']:.0f} %"
    )
    return leave(headless)


if __name__ == "__main__":
    raise SystemExit(main())
