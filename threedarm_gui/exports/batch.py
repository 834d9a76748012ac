"""A whole study at once: every session under a folder tree, tracked, angled and summarised.

For each session ``DIR/<path>/NAME.csv`` the outputs go to ``OUT/<path>/NAME/``:

* ``NAME.csv`` + ``NAME.json``: what ``threedarm process`` writes (positions, quaternions,
  the calibration used);
* ``NAME.angles.csv``: what ``threedarm angles`` writes (``t`` and the angles, deg);
* ``NAME.metrics.json``: what ``threedarm metrics --json`` prints (ROM, repetitions and
  exposure of the tracked part, after the calibration);
* ``NAME.batch.json``: the stamp: the source's size and modification time, the options and
  the app version it was processed with, and its summary row. A session whose stamp
  matches is up to date and is not processed again (an interrupted run resumes).

``OUT/summary.csv`` and ``OUT/summary.parquet`` hold one row per session, sorted by path
(``SUMMARY_COLUMNS``; the last ones, ``RUN_COLUMNS``, describe the run, not the session).
A bad file never stops the run: its row has ``status`` ``failed`` and the one-line reason.

:func:`process_one` is what runs in a worker process (local pool or Dask worker); it never
raises and returns the row.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui import __version__
from threedarm_gui.core.joint_angles import ANGLE_COLUMNS
from threedarm_gui.core.json_values import finite_or_none
from threedarm_gui.exports.tracked import TrackedSession

Array = NDArray[np.float64]

STAMP_FORMAT = "threedarm-batch/1"
INCLINATION_THRESHOLDS = (20, 30, 45, 60, 90)
INCLINATION_PERCENTILES = (10, 50, 90, 99)
_ANGLES = tuple(c.removesuffix("_deg") for c in ANGLE_COLUMNS)

#: Summary columns about the session (identical whoever processes it, wherever).
SESSION_COLUMNS: tuple[str, ...] = (
    "session", "status", "reason", "side", "calibration", "upper_length_m",
    "lower_length_m", "samples", "rate_hz", "duration_s", "tracked_s",
    *(f"{a}_{k}" for a in _ANGLES for k in ("min_deg", "max_deg", "reps")),
    *(f"inclination_above_{th}_pct" for th in INCLINATION_THRESHOLDS),
    *(f"inclination_p{q}_deg" for q in INCLINATION_PERCENTILES),
    "inclination_mean_deg", "inclination_max_deg", "movement_frequency_per_min",
)  # fmt: skip
#: Summary columns about the run: whether the row was reused from an up-to-date stamp,
#: how long processing took (s) and when it finished (UTC).
RUN_COLUMNS: tuple[str, ...] = ("reused", "process_s", "processed_at")
SUMMARY_COLUMNS: tuple[str, ...] = SESSION_COLUMNS + RUN_COLUMNS


@dataclass(frozen=True)
class BatchOptions:
    """Tracking options, as ``threedarm process`` takes them, plus ``report``."""

    calibration: str = "aligned"
    upper_length: float | None = None
    lower_length: float | None = None
    side: str | None = None
    filter: str = "ekf"
    still: float = 10.0
    report: bool = False
    #: ``--imu-calibration``: one file of sensor corrections for every session (a path).
    imu_calibration: str | None = None
    #: ``--no-self-calibration``.
    no_self_calibration: bool = False

    def process_args(self, session: Path) -> argparse.Namespace:
        """The namespace ``cmd_process.track`` reads."""
        d = asdict(self)
        d.pop("report")
        imu = d.pop("imu_calibration")
        return argparse.Namespace(
            session=session, command="batch", imu_calibration=None if imu is None else Path(imu),
            **d,
        )  # fmt: skip


@dataclass(frozen=True)
class SessionJob:
    """One session: ``source`` file, ``rel`` its path under the study folder (posix),
    ``out_dir`` where its outputs go."""

    source: Path
    rel: str
    out_dir: Path

    @property
    def name(self) -> str:
        return self.source.stem

    @property
    def stamp(self) -> Path:
        return self.out_dir / f"{self.name}.batch.json"

    def outputs(self, report: bool) -> list[Path]:
        n = self.name
        files = [f"{n}.csv", f"{n}.json", f"{n}.angles.csv", f"{n}.metrics.json"]
        if report:
            files.append(f"{n}.report.pdf")
        return [self.out_dir / f for f in files]


def find_sessions(root: Path, out: Path) -> list[SessionJob]:
    """Every ``*.csv`` under ``root`` except truth files and anything under ``out``,
    sorted by path. Files that are not sessions are kept: they fail with their reason."""
    root, out = root.resolve(), out.resolve()
    jobs = []
    for p in sorted(root.rglob("*.csv")):
        rp = p.resolve()
        if rp.is_relative_to(out) or p.name.endswith(".truth.csv") or not p.is_file():
            continue
        rel = p.relative_to(root)
        jobs.append(SessionJob(rp, rel.as_posix(), out / rel.parent / p.stem))
    return jobs


def _file_id(path: Path) -> list[int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def source_key(job: SessionJob, options: BatchOptions) -> dict[str, Any]:
    """What the outputs depend on: the session file and its sidecar, options, app version."""
    return {
        "source": job.rel,
        "csv": _file_id(job.source),
        "sidecar": _file_id(job.source.with_suffix(".json")),
        "options": asdict(options),
        "app_version": __version__,
    }


def up_to_date_row(job: SessionJob, options: BatchOptions) -> dict[str, Any] | None:
    """The stored summary row when the stamp matches and every output exists, else None."""
    try:
        stamp = json.loads(job.stamp.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if stamp.get("format") != STAMP_FORMAT or stamp.get("key") != source_key(job, options):
        return None
    if not all(p.is_file() for p in job.outputs(options.report)):
        return None
    row = stamp.get("row")
    return dict(row, reused=True) if isinstance(row, dict) else None


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())


def _row_from(job: SessionJob, tracked: TrackedSession, metrics: dict[str, Any]) -> dict[str, Any]:
    r = tracked.result
    c = r.calibration
    exp = metrics["exposure"]
    row: dict[str, Any] = {
        "session": job.rel, "status": "ok", "reason": "", "side": c.side,
        "calibration": c.method, "upper_length_m": float(c.upper_length_m),
        "lower_length_m": float(c.lower_length_m), "samples": len(r),
        "rate_hz": tracked.rate_hz, "duration_s": metrics["duration_s"],
        "tracked_s": exp["tracked_s"],
    }  # fmt: skip
    for a in _ANGLES:
        row[f"{a}_min_deg"] = metrics["rom_deg"][a]["min"]
        row[f"{a}_max_deg"] = metrics["rom_deg"][a]["max"]
        row[f"{a}_reps"] = metrics["repetitions"][a]
    for th in INCLINATION_THRESHOLDS:
        row[f"inclination_above_{th}_pct"] = exp["inclination_above_pct"][str(th)]
    for q in INCLINATION_PERCENTILES:
        row[f"inclination_p{q}_deg"] = exp["inclination_percentiles_deg"][str(q)]
    row["inclination_mean_deg"] = exp["inclination_mean_deg"]
    row["inclination_max_deg"] = exp["inclination_max_deg"]
    row["movement_frequency_per_min"] = exp["movement_frequency_per_min"]
    return row


def failed_row(rel: str, reason: str) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(SUMMARY_COLUMNS)
    row.update(session=rel, status="failed", reason=reason)
    return row


def _clean(v: Any) -> Any:
    """JSON has no NaN: unknown figures become null."""
    if isinstance(v, float):
        return finite_or_none(v)
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


def _process(job: SessionJob, options: BatchOptions) -> dict[str, Any]:
    """Tracking, angles and metrics exactly as ``process``, ``angles`` and ``metrics``."""
    from threedarm_gui.cli.cmd_angles import session_angles, write_angles
    from threedarm_gui.cli.cmd_metrics import json_safe
    from threedarm_gui.cli.cmd_process import write_result
    from threedarm_gui.core.session_metrics import session_metrics
    from threedarm_gui.storage.atomic import atomic_write_text

    sa = session_angles(options.process_args(job.source))
    n = job.name
    job.out_dir.mkdir(parents=True, exist_ok=True)
    write_result(job.out_dir / f"{n}.csv", sa.result, source=job.source, filter_name=options.filter)
    write_angles(job.out_dir / f"{n}.angles.csv", sa)
    metrics = session_metrics(sa.t, sa.angles, sa.tracked, sa.tasks, sa.side)
    atomic_write_text(
        job.out_dir / f"{n}.metrics.json",
        json.dumps(json_safe({"source": job.rel, **metrics}), indent=2) + "\n",
    )
    if options.report:
        _report(job, options)
    tracked = TrackedSession(n, sa.result, sa.meta, options.still)
    return _row_from(job, tracked, metrics)


def _report(job: SessionJob, options: BatchOptions) -> None:
    import argparse

    from threedarm_gui.cli import cmd_report

    # The report command's own parser (its defaults), without importing every command.
    parser = argparse.ArgumentParser(prog="threedarm")
    cmd_report.register(parser.add_subparsers())
    argv = ["report", str(job.source), "-o", str(job.out_dir / f"{job.name}.report.pdf")]
    argv += ["--calibration", options.calibration, "--still", str(options.still)]
    given = {
        "--imu-calibration": options.imu_calibration,
        "--upper-length": options.upper_length,
        "--lower-length": options.lower_length,
        "--side": options.side,
    }
    for flag, v in given.items():
        if v is not None:
            argv += [flag, str(v)]
    if options.no_self_calibration:
        argv.append("--no-self-calibration")
    args = parser.parse_args(argv)
    if int(args.func(args)) != 0:
        raise ValueError("the report failed")


def process_one(job: SessionJob, options: BatchOptions) -> dict[str, Any]:
    """Process one session and stamp it; never raises (a failure is a ``failed`` row)."""
    t0 = time.perf_counter()
    try:
        row = _process(job, options)
    except Exception as exc:  # a bad file is listed with its reason, the study goes on
        row = failed_row(job.rel, _one_line(exc))
    row["reused"] = False
    row["process_s"] = round(time.perf_counter() - t0, 3)
    row["processed_at"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    if row["status"] == "ok":
        from threedarm_gui.storage.atomic import atomic_write_text

        stamp = {"format": STAMP_FORMAT, "key": source_key(job, options), "row": _clean(row)}
        try:
            atomic_write_text(job.stamp, json.dumps(stamp, indent=1) + "\n")
        except OSError as exc:
            row.update(status="failed", reason=f"cannot write {job.stamp}: {_one_line(exc)}")
    return row


def default_jobs() -> int:
    """Every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


Progress = Callable[[int, int, dict[str, Any]], None]


def _one_reader_thread() -> None:
    """Worker start: the pool already keeps every core busy, so a worker's reader parses in
    one thread and its angles and metrics use no second thread (two per worker would only
    compete for the same cores)."""
    from threedarm_gui.core import second_thread
    from threedarm_gui.storage import session_reader

    session_reader.parallel_parse = False
    second_thread.enabled = False


def run_local(
    jobs: list[SessionJob], options: BatchOptions, n_jobs: int
) -> Iterator[dict[str, Any]]:
    """Rows as sessions finish: in this process for one job, else a process pool."""
    if n_jobs <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield process_one(job, options)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # fork shares what the parent loaded (compiled kernels); spawn where there is no fork.
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    if method == "fork":
        # Load once here what every session needs, so each worker starts with it.
        import scipy.signal  # noqa: F401  (repetitions; slow to import)

        import threedarm_gui.core.exposure
        import threedarm_gui.core.range_of_motion
        import threedarm_gui.storage  # noqa: F401
        from threedarm_gui.core.warmup import compile_tracking_kernels

        compile_tracking_kernels()
    ctx = multiprocessing.get_context(method)
    init = _one_reader_thread if n_jobs >= (os.cpu_count() or 1) else None
    with ProcessPoolExecutor(max_workers=n_jobs, mp_context=ctx, initializer=init) as pool:
        futures = {pool.submit(process_one, job, options): job for job in jobs}
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except BrokenProcessPool as exc:
                    yield failed_row(futures[fut].rel, f"worker process died: {_one_line(exc)}")
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def run_dask(
    jobs: list[SessionJob], options: BatchOptions, address: str
) -> Iterator[dict[str, Any]]:
    """Rows as sessions finish on the Dask cluster at ``address`` (workers must see the
    study and output folders at the same paths, and have threedarm installed)."""
    import distributed

    # distributed is untyped: reach it through Any.
    dist: Any = distributed
    with dist.Client(address, timeout=30) as client:
        futures = client.map(process_one, jobs, [options] * len(jobs), pure=False)
        by_key = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        for fut in dist.as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:  # the worker was lost, not a bad file
                yield failed_row(by_key[fut.key].rel, f"dask task failed: {_one_line(exc)}")


def run_batch(
    jobs: list[SessionJob],
    options: BatchOptions,
    *,
    n_jobs: int = 1,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """Every session's row (up-to-date ones reused), sorted by session path."""
    rows: list[dict[str, Any]] = []
    todo: list[SessionJob] = []
    for job in jobs:
        stored = up_to_date_row(job, options)
        if stored is None:
            todo.append(job)
        else:
            rows.append(stored)
    total = len(jobs)
    if progress:
        for row in rows:
            progress(len(rows), total, row)
    runner: Iterable[dict[str, Any]] = (
        run_dask(todo, options, scheduler) if scheduler else run_local(todo, options, n_jobs)
    )
    for row in runner:
        rows.append(row)
        if progress:
            progress(len(rows), total, row)
    return sorted(rows, key=lambda r: str(r["session"]))


def write_summary(rows: list[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """``OUT/summary.csv`` and ``OUT/summary.parquet`` (one row per session)."""
    import pandas as pd

    df = pd.DataFrame([{c: r.get(c) for c in SUMMARY_COLUMNS} for r in rows],
                      columns=list(SUMMARY_COLUMNS))  # fmt: skip
    for c in SUMMARY_COLUMNS:
        if c.endswith("_reps") or c == "samples":
            df[c] = df[c].astype("Int64")
        elif c in ("session", "status", "reason", "side", "calibration", "processed_at"):
            df[c] = df[c].astype("string")
        elif c == "reused":
            df[c] = df[c].astype("boolean")
        else:
            df[c] = df[c].astype("float64")
    out.mkdir(parents=True, exist_ok=True)
    csv, parquet = out / "summary.csv", out / "summary.parquet"
    tmp_csv, tmp_pq = csv.with_name(csv.name + ".tmp"), parquet.with_name(parquet.name + ".tmp")
    df.to_csv(tmp_csv, index=False, float_format="%.9g")
    df.to_parquet(tmp_pq, index=False, engine="pyarrow")
    tmp_csv.replace(csv)
    tmp_pq.replace(parquet)
    return csv, parquet
