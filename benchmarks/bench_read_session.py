"""Benchmark reading a long session file and writing a large processed table.

Generates a synthetic two-sensor 50 Hz session (default 8 hours: 2.88 M rows) in a
temporary directory, then times the candidate readers and writers and prints a table of
rows, seconds and rows/s. Candidates whose package is not installed (pandas, pyarrow)
are listed as skipped. Usage::

    python benchmarks/bench_read_session.py [--hours 8] [--rate 50] [--skip-slow]
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from threedarm_gui.storage import csv_parse
from threedarm_gui.storage.csv_format import write_table
from threedarm_gui.storage.session_reader import read_session
from threedarm_gui.storage.session_writer import SessionWriter


def make_session(path: Path, hours: float, rate_hz: float, seed: int = 0) -> int:
    """Write a synthetic two-sensor session; returns the number of rows."""
    rng = np.random.default_rng(seed)
    n = int(hours * 3600 * rate_hz)
    rows = 0
    with SessionWriter(path, {"side": "right"}, sensors=("upper", "lower")) as w:
        chunk = 200_000
        for start in range(0, n, chunk):
            m = min(chunk, n - start)
            t = (start + np.arange(m)) / rate_hz
            for k, sensor in enumerate(("upper", "lower")):
                ts = t + k * 0.0031 + rng.uniform(0, 1e-3, m)
                # Quantised like a 16-bit IMU: ±4 g, ±2000 °/s, 0.15 µT steps.
                acc = np.round(
                    (np.array([0.1, -0.2, 9.81]) + rng.normal(0, 0.5, (m, 3))) * 8192 / 9.81
                )
                gyr = np.round(rng.normal(0, 0.8, (m, 3)) * 16.4 * 180 / np.pi)
                mag = np.round((np.array([21.0, -4.0, -40.0]) + rng.normal(0, 1, (m, 3))) / 0.15)
                w.write_arrays(
                    sensor,
                    ts,
                    acc * 9.81 / 8192,
                    gyr * np.pi / 180 / 16.4,
                    mag * 0.15,
                )
                rows += m
    return rows


def time_it(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall, CPU) seconds of one call; CPU time is less disturbed by other processes."""
    c0 = time.process_time()
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def scaled(times: tuple[float, float], factor: float) -> tuple[float, float]:
    return times[0] * factor, times[1] * factor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=8.0, help="session length (h)")
    ap.add_argument("--rate", type=float, default=50.0, help="rate per sensor (Hz)")
    ap.add_argument("--skip-slow", action="store_true", help="skip loadtxt and savetxt")
    args = ap.parse_args()

    results: list[tuple[str, int, tuple[float, float] | None]] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.csv"
        rows = 0

        def generate() -> None:
            nonlocal rows
            rows = make_session(path, args.hours, args.rate)

        results.append(("generate (SessionWriter.write_arrays)", 0, time_it(generate)))
        results[-1] = (results[-1][0], rows, results[-1][2])
        size_mb = path.stat().st_size / 1e6
        data = path.read_bytes()

        # Warm the compiled kernels (cached on disk after the first run).
        small = Path(tmp) / "small.csv"
        small.write_bytes(data[:100_000].rsplit(b"\n", 1)[0] + b"\n")
        read_session(small)

        results.append(("read_session (validated)", rows, time_it(lambda: read_session(path))))
        results.append(
            (
                "read_session (no unit checks)",
                rows,
                time_it(lambda: read_session(path, unit_checks=False)),
            )
        )

        def kernel_only() -> None:
            buf = np.frombuffer(path.read_bytes(), dtype=np.uint8)
            pos = int(np.argmax(buf == 10)) + 1
            cap = int(csv_parse.count_newlines(buf)) + 1
            vals = np.empty((cap, 10))
            blob = np.frombuffer(b"upperlower", dtype=np.uint8).copy()
            offs = np.array([0, 5, 10], dtype=np.int64)
            csv_parse.parse_rows(
                buf,
                pos,
                0,
                10,
                blob,
                offs,
                vals,
                np.empty(cap, np.int16),
                np.empty(cap, np.int64),
                np.empty(cap, np.uint8),
            )

        results.append(("parse kernel only (bytes → arrays)", rows, time_it(kernel_only)))

        if not args.skip_slow:

            def loadtxt() -> None:
                text = path.read_bytes().replace(b",upper,", b",0,").replace(b",lower,", b",1,")
                np.loadtxt(io.BytesIO(text), delimiter=",", skiprows=1)

            results.append(("numpy.loadtxt (sensor mapped)", rows, time_it(loadtxt)))
        try:
            import pandas as pd

            def pandas_c() -> None:
                df = pd.read_csv(path, engine="c", dtype={"sensor": "category"})
                df[["t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"]].to_numpy()

            results.append(("pandas.read_csv (C engine)", rows, time_it(pandas_c)))
        except ImportError:
            results.append(("pandas.read_csv (not installed)", rows, None))
        try:
            import pyarrow.csv as pacsv

            def arrow() -> None:
                table = pacsv.read_csv(path)
                cols = [c for c in table.column_names if c != "sensor"]
                np.column_stack([table[c].to_numpy() for c in cols])
                table["sensor"].to_numpy()

            results.append(("pyarrow.csv.read_csv (threads)", rows, time_it(arrow)))
        except ImportError:
            results.append(("pyarrow.csv (not installed)", rows, None))

        # Writing a processed output: half the rows (one output per sample pair), 20 columns.
        n_out = rows // 2
        rng = np.random.default_rng(1)
        cols = [np.arange(n_out) / args.rate] + [rng.normal(0, 0.3, n_out) for _ in range(19)]
        header = ["t"] + [f"c{i}" for i in range(19)]
        fmts = ["%.6f"] + ["%.7g"] * 19
        out = Path(tmp) / "out.csv"
        results.append(
            ("write_table 20 columns", n_out, time_it(lambda: write_table(out, header, cols, fmts)))
        )
        if not args.skip_slow:
            m = min(n_out, 100_000)
            block = np.column_stack([c[:m] for c in cols])
            dt = time_it(lambda: np.savetxt(Path(tmp) / "s.csv", block, fmt=fmts, delimiter=","))
            results.append(
                (f"np.savetxt 20 columns ({m} rows, scaled)", n_out, scaled(dt, n_out / m))
            )
            row_fmt = ",".join(fmts) + "\n"

            def percent() -> None:
                with open(Path(tmp) / "p.csv", "w") as f:
                    for s in range(0, m, 1000):
                        sub = block[s : s + 1000]
                        f.write((row_fmt * sub.shape[0]) % tuple(sub.ravel()))

            results.append(
                (f"chunked %-format ({m} rows, scaled)", n_out, scaled(time_it(percent), n_out / m))
            )

    print(
        f"session: {args.hours:g} h, 2 sensors at {args.rate:g} Hz, {rows} rows, {size_mb:.0f} MB"
    )
    print(f"{'approach':45s} {'rows':>10s} {'wall s':>8s} {'CPU s':>8s} {'rows/s':>12s}")
    for name, n, sec in results:
        if sec is None:
            print(f"{name:45s} {n:10d} {'-':>8s} {'-':>8s} {'-':>12s}")
        else:
            print(f"{name:45s} {n:10d} {sec[0]:8.2f} {sec[1]:8.2f} {n / sec[0]:12.0f}")
    print("(rows/s from wall time; CPU time counts all threads; both on a machine shared")
    print(" with other work vary from run to run)")


if __name__ == "__main__":
    main()
