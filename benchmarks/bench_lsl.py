"""LSL benchmark: the app's "Stream to LSL" with two simulated 100 Hz sensors in real time,
received by a pylsl inlet in the same process (``tests/ui/lsl_app_run.py`` does the run).

Sample-to-outlet latency: from the moment the later of a pose's two sensor samples reached
the app's sink to the moment the outlet had the pose (``push_sample`` returned), both on the
LSL clock (``pylsl.local_clock``); the target is p95 ≤ 30 ms. Beside it, in the same run:
sample-to-inlet (adds LSL's transport and the inlet thread's polling) and what pushing from
the 40 Hz repaint timer would have measured (the first repaint tick that could see the pose).
Also the fraction of poses received, the fraction in order, and |timestamp − true sample
time| (the simulator's clock).

    python benchmarks/bench_lsl.py                 # 30 s, window shown (GL) under Xvfb
    python benchmarks/bench_lsl.py --seconds 10 --offscreen

Prints a table (markdown). Needs pylsl; without --offscreen, PyVirtualDisplay + Xvfb (or a
display).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def row(name: str, x_s: np.ndarray, target: str = "") -> str:
    ms = np.asarray(x_s) * 1000.0
    if not ms.size:
        return f"| {name} | – | – | – | – | 0 | {target} |"
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return f"| {name} | {p50:.1f} | {p95:.1f} | {p99:.1f} | {ms.max():.1f} | {ms.size} | {target} |"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="measured streaming time (s)")
    ap.add_argument("--offscreen", action="store_true", help="Qt offscreen, no GL painting")
    ap.add_argument("--still", type=float, default=3.0, help="still pose (s)")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]

    from headless_app import leave, open_app, run

    from tests.ui.lsl_app_run import LslRun, run_app_stream

    headless = open_app("bench_lsl", offscreen=args.offscreen, still_s=args.still)
    window = headless.window

    async def stream() -> LslRun:
        while not window.kernels.is_ready():
            await asyncio.sleep(0.2)
        out = await run_app_stream(window, args.seconds)
        await window.shutdown()
        return out

    res = run(headless, stream)

    mode = "offscreen (no GL)" if args.offscreen else "window shown, GL under Xvfb"
    print(f"## LSL benchmark: 2 simulated sensors × 100 Hz in real time, {mode}, "
          f"{args.seconds:g} s, load average {load_before:.1f} before / "
          f"{os.getloadavg()[0]:.1f} after on {os.cpu_count()} cores\n")  # fmt: skip
    print("| latency (ms) | p50 | p95 | p99 | max | poses | target |")
    print("|---|---|---|---|---|---|---|")
    print(row("sample → outlet (push from the fusion worker)", res.to_outlet_s, "p95 ≤ 30"))
    print(row("sample → inlet (same process)", res.to_inlet_s))
    print(row("sample → repaint tick (earlier design)", res.repaint_s))
    print(row("delivery before arrival (simulator tick; not counted)", res.extra["delivery_s"]))
    err = np.abs(res.stamp_error_s) * 1000.0
    print()
    print(f"received {res.received}/{res.expected} poses "
          f"({100.0 * res.received / max(res.expected, 1):.2f} %), "
          f"in order {100.0 * res.in_order:.2f} %, "
          f"|timestamp − sample time| p50 {np.median(err):.2f} ms, max {err.max():.2f} ms; "
          f"display queue dropped {res.extra['dropped_by_display_queue']}")  # fmt: skip
    return leave(headless)


if __name__ == "__main__":
    raise SystemExit(main())
