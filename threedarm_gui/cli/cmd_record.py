"""``threedarm record``: headless recording from two Bluetooth LE IMUs into a session file.

Writes ``NAME.csv`` in the session format (columns ``t,sensor,ax..mz`` plus ``seq``, the
sample index on the device's time line, and ``gap``, 1 on the first sample after a link
gap) and ``NAME.json`` with the devices, counters and gaps, through the storage layer's
``SessionWriter``: rows reach the file at least every ``FLUSH_PERIOD_S`` (a timer flushes
even when no sample arrives), so a killed recording loses at most that much and
``threedarm_gui.storage.recover_session`` makes it readable again. SIGINT and SIGTERM stop
the recording early and close the file properly (sidecar marked complete, exit 128+signal).

``--simulated`` records the app's simulated person (two simulated IMUs, in real time)
instead of Bluetooth devices: to try the recorder, and for tests of crashes and full disks.

``--task-markers NAME`` takes the recording's task marks from the LSL marker stream ``NAME``
(``"<label> start"`` / ``"<label> end"`` events, see ``core.marker_tasks``), mapped onto the
file's time line (``exports.lsl_marker_inlet``) into the sidecar's ``tasks``, with
``lsl_markers`` saying where they came from and which events made no task.

When the file cannot be written any more (disk full, folder read-only or gone) the
recording stops at once: one line on stderr says why and where the rows recorded so far
are (they are kept, the sidecar is finalised when possible), and the exit status is 4.

Exit status 0 when both sensors streamed to the end, 3 when a sensor failed mid-way (the
file holds everything that arrived), 4 when the file could not be written any more,
130/143 when interrupted, 1 on a user error (with a one-line reason).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime
import logging
import signal
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from threedarm_gui.cli.errors import UserError
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample
from threedarm_gui.storage.errors import RecordingStoppedError

EXTRA_COLUMNS = ("seq", "gap")
EXIT_SENSOR_FAILED = 3
EXIT_STORAGE_FAILED = 4
#: Seconds between timer flushes of the session file (and the writer's own interval).
FLUSH_PERIOD_S = 0.1

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "record",
        help="record two Bluetooth LE IMUs into a session file",
        description="Connect the upper-arm and forearm IMUs, stream both for --duration "
        "seconds (reconnecting after link loss) and write NAME.csv + NAME.json.",
    )
    p.add_argument("--upper", metavar="ID", help="upper-arm device id (default: remembered)")
    p.add_argument("--lower", metavar="ID", help="forearm device id (default: remembered)")
    p.add_argument("--driver", metavar="NAME", help="pandlet, thingy52, movella-dot, witmotion")
    p.add_argument("--duration", type=float, required=True, metavar="S", help="seconds")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="NAME.csv")
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate where settable")
    p.add_argument("--profile", type=Path, metavar="TOML", help="Pandlet profile file")
    p.add_argument("--side", choices=("right", "left"), default="right")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S")
    p.add_argument(
        "--reconnect-limit",
        type=float,
        default=30.0,
        metavar="S",
        help="give a sensor up when it does not come back within S s (30)",
    )
    p.add_argument(
        "--scan-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="scan time to identify devices when --driver is not given",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing NAME.csv")
    p.add_argument(
        "--simulated",
        action="store_true",
        help="record the simulated person instead of Bluetooth devices (trying it, tests)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument(
        "--task-markers",
        metavar="NAME",
        help="task marks from the LSL marker stream NAME ('<label> start' / '<label> end')",
    )
    p.add_argument(
        "--markers-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="how long to look for the marker stream before giving up (5)",
    )
    p.set_defaults(func=run)


def _resolve(args: argparse.Namespace) -> dict[str, Any]:
    """{sensor: DeviceInfo} from the arguments, the remembered pair, or a scan."""
    from threedarm_gui.devices.base import DeviceInfo
    from threedarm_gui.devices.ble.discovery import BleDiscovery
    from threedarm_gui.devices.ble.drivers import DRIVER_NAMES
    from threedarm_gui.devices.ble.pair_store import remembered_pair

    if args.driver is not None and args.driver not in DRIVER_NAMES:
        raise UserError(f"unknown driver {args.driver!r}; choose from {', '.join(DRIVER_NAMES)}")
    pair = remembered_pair()
    ids = {UPPER: args.upper, LOWER: args.lower}
    for sensor in (UPPER, LOWER):
        if ids[sensor] is None:
            if sensor not in pair:
                raise UserError(
                    f"--{sensor} ID is required (no remembered pair; see `threedarm scan`)"
                )
            ids[sensor] = pair[sensor].id
    if ids[UPPER] == ids[LOWER]:
        raise UserError("--upper and --lower must be two different devices")
    known = {d.id: d for d in pair.values()}
    out: dict[str, DeviceInfo] = {}
    missing = []
    for sensor, dev_id in ids.items():
        if args.driver is not None:
            out[sensor] = DeviceInfo(
                dev_id, known[dev_id].name if dev_id in known else dev_id, args.driver
            )
        elif dev_id in known:
            out[sensor] = known[dev_id]
        else:
            missing.append(sensor)
    if missing:
        found = asyncio.run(BleDiscovery(profile_path=args.profile).discover(args.scan_timeout))
        by_id = {i.id.upper(): i for i in found}
        for sensor in missing:
            info = by_id.get(str(ids[sensor]).upper())
            if info is None:
                raise UserError(
                    f"{sensor} device {ids[sensor]} was not found by a {args.scan_timeout:g} s "
                    "scan; give --driver NAME or check that it is on and in range"
                )
            out[sensor] = info
    return out


class RecordingSink:
    """The sources' sink: every sample into the ``SessionWriter``; a sample the writer
    refuses (its time going back) is counted and logged instead of stopping the source.
    When the file cannot be written any more the error is kept in ``failure`` and
    ``on_failure`` is called (it stops the recording)."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self.refused = 0
        self.failure: OSError | None = None
        self.on_failure: Callable[[], None] = lambda: None
        #: Also told of every sample as it arrives (the marker stream's clock map).
        self.on_sample: Callable[[ImuSample], None] | None = None

    def fail(self, exc: OSError) -> None:
        if self.failure is None:
            self.failure = exc
            self.on_failure()

    def __call__(self, sample: ImuSample) -> None:
        if self.on_sample is not None:
            self.on_sample(sample)
        try:
            self.writer.write(sample)
        except RecordingStoppedError as exc:
            self.fail(exc)
        except ValueError as exc:
            self.refused += 1
            log.warning("sample not written: %s", exc)

    def flush(self) -> None:
        try:
            self.writer.flush()
        except RecordingStoppedError as exc:
            self.fail(exc)


async def _flush_periodically(
    sink: RecordingSink, period_s: float, also: Callable[[], object] | None = None
) -> None:
    """Flush on a timer, so rows reach the disk when samples stop arriving too (and call
    ``also``, e.g. to take the marker stream's new events)."""
    while True:
        await asyncio.sleep(period_s)
        sink.flush()
        if also is not None:
            also()


async def _record_until_done_or_signal(
    record: Callable[..., Any],
    sources: Mapping[str, Any],
    duration_s: float,
    sink: RecordingSink,
    progress: Callable[[dict[str, Any]], None],
    also: Callable[[], object] | None = None,
) -> tuple[dict[str, Any], int | None]:
    """Run ``record`` with the flush timer and SIGINT/SIGTERM handlers that stop it early;
    returns (final statuses, the signal number that stopped it or None)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    got: list[int] = []

    def on_signal(signum: int) -> None:
        got.append(signum)
        stop.set()

    sink.on_failure = stop.set

    handled = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):  # not on every platform
            loop.add_signal_handler(sig, on_signal, int(sig))
            handled.append(sig)
    flusher = asyncio.create_task(_flush_periodically(sink, FLUSH_PERIOD_S, also))
    try:
        final = await record(sources, duration_s, sink, progress, stop=stop)
    finally:
        flusher.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await flusher
        for sig in handled:
            loop.remove_signal_handler(sig)
    return final, (got[0] if got else None)


def _device_meta(infos: Mapping[str, Any], sources: Mapping[str, Any], final: Any) -> Any:
    out = {}
    for s, i in infos.items():
        driver = getattr(sources[s], "driver", None)
        aligner = getattr(sources[s], "aligner", None)
        out[s] = {
            "id": i.id,
            "name": i.name,
            "driver": i.driver,
            "rate_hz": getattr(driver, "rate_hz", None),
            "state": final[s].state.value,
            "message": final[s].message,
            "received": final[s].received,
            "lost": final[s].lost,
            "duplicates": final[s].duplicates,
            "malformed": final[s].malformed,
            "gaps_s": [[round(a, 6), round(b, 6)] for a, b in final[s].gaps],
        }
        if aligner is not None:
            out[s]["clock_drift_ppm"] = round(aligner.drift * 1e6, 1)
    return out


def _open_ble(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], Any]:
    """(device infos, sources, session clock) of the two Bluetooth LE sensors."""
    from threedarm_gui.devices.ble.discovery import BleDiscovery
    from threedarm_gui.devices.ble.pandlet_profile import ProfileError
    from threedarm_gui.devices.registry import DeviceUnavailableError

    try:
        infos = _resolve(args)
        drivers = sorted({i.driver for i in infos.values()})
        discovery = BleDiscovery(
            drivers,
            rate_hz=args.rate,
            profile_path=args.profile,
            connect_timeout_s=args.connect_timeout,
            reconnect_limit_s=args.reconnect_limit,
        )
        sources = {s: discovery.open(i, s) for s, i in infos.items()}
    except (ProfileError, DeviceUnavailableError) as exc:  # the latter: no usable Bluetooth
        raise UserError(str(exc)) from None
    return infos, sources, discovery.clock.now


def _open_simulated(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], Any]:
    """(device infos, sources, session clock) of the simulated person's two sensors."""
    import time

    from threedarm_gui.devices.simulated import Scenario, SimSettings, SimulatedArm

    if args.rate is not None and not 1.0 <= args.rate <= 2000.0:
        raise UserError("--rate must be 1–2000 Hz")
    arm = SimulatedArm(
        SimSettings(rate_hz=args.rate or 100.0, side=args.side), Scenario("protocol")
    )
    sources = {s: arm.sources[s] for s in (UPPER, LOWER)}
    t0 = time.monotonic()
    return {s: src.info for s, src in sources.items()}, sources, lambda: time.monotonic() - t0


def _open_markers(args: argparse.Namespace) -> Any:
    """The ``MarkerTaskFeed`` of ``--task-markers`` (a user error when there is none)."""
    try:
        from threedarm_gui.exports.lsl_marker_inlet import (
            MarkerStreamError,
            MarkerTaskFeed,
            open_marker_inlet,
        )

        return MarkerTaskFeed(open_marker_inlet(args.task_markers, args.markers_timeout))
    except ImportError:
        raise UserError("--task-markers needs pylsl: pip install 'threedarm[exports]'") from None
    except MarkerStreamError as exc:
        raise UserError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from threedarm_gui.devices.base import DeviceState
    from threedarm_gui.devices.ble.recording import record
    from threedarm_gui.storage.session_writer import SessionWriter
    from threedarm_gui.storage.sidecar import sidecar_path

    if not args.duration > 0:
        raise UserError("--duration must be a positive number of seconds")
    if args.output.suffix.lower() != ".csv":
        raise UserError(f"output {args.output} must end in .csv")
    if args.output.exists() and not args.force:
        raise UserError(f"{args.output} exists; give --force to overwrite it")
    markers = _open_markers(args) if args.task_markers else None
    infos, sources, clock_now = (_open_simulated if args.simulated else _open_ble)(args)

    def progress(statuses: dict[str, Any]) -> None:
        if args.quiet:
            return
        parts = [
            f"{s}: {st.state.value} {st.rate_hz:.0f} Hz rx {st.received} lost {st.lost}"
            for s, st in statuses.items()
        ]
        print(f"[{clock_now():6.1f} s] " + " | ".join(parts), file=sys.stderr)

    meta: dict[str, Any] = {
        "side": args.side,
        "recorded_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "source": "threedarm record (simulated)"
        if args.simulated
        else "threedarm record (Bluetooth LE)",
        "devices": {s: {"id": i.id, "name": i.name, "driver": i.driver} for s, i in infos.items()},
    }
    extra_columns: tuple[str, ...] = () if args.simulated else EXTRA_COLUMNS
    if extra_columns:
        meta["extra_column_meaning"] = {
            "seq": "sample index on the device time line",
            "gap": "1 = first sample after a link gap",
        }
    try:
        writer = SessionWriter(
            args.output,
            meta,
            sensors=(UPPER, LOWER),
            extra_columns=extra_columns,
            overwrite=args.force,
            flush_interval_s=FLUSH_PERIOD_S,
        )
    except OSError as exc:
        raise UserError(f"cannot create {args.output}: {exc.strerror or exc}") from None
    sink = RecordingSink(writer)
    if markers is not None:
        sink.on_sample = markers.observe_sample
    try:
        final, signum = asyncio.run(
            _record_until_done_or_signal(
                record,
                sources,
                args.duration,
                sink,
                progress,
                markers.poll if markers is not None else None,
            )
        )
    except ConnectionError as exc:
        with contextlib.suppress(OSError):
            writer.close()
        args.output.unlink(missing_ok=True)
        sidecar_path(args.output).unlink(missing_ok=True)
        raise UserError(str(exc)) from None
    except BaseException:
        with contextlib.suppress(OSError):  # the error that got here matters more
            writer.close()  # every row written is complete: the file stays readable
        raise
    writer.meta["devices"] = _device_meta(infos, sources, final)
    if signum is not None:
        writer.meta["interrupted_by"] = signal.Signals(signum).name
    if sink.refused:
        writer.meta["refused_samples"] = sink.refused
    if markers is not None:
        markers.poll()
        writer.meta.update(markers.sidecar_values(0.0))  # the file is on the session clock
        markers.inlet.close()
    try:
        writer.close()
    except RecordingStoppedError as exc:
        sink.fail(exc)
    if sink.failure is not None:
        print(f"threedarm record: error: {sink.failure}", file=sys.stderr)
        return EXIT_STORAGE_FAILED
    if not args.simulated:
        from threedarm_gui.devices.ble.pair_store import remember_pair

        remember_pair(infos)
    failed = [s for s, st in final.items() if st.state == DeviceState.FAILED]
    for s, st in final.items():
        print(
            f"{s}: {infos[s].id} {st.state.value}: {st.received} samples, {st.lost} lost, "
            f"{st.duplicates} duplicates, {st.malformed} malformed, {len(st.gaps)} gaps"
            + (f" ({st.message})" if s in failed else ""),
            file=sys.stderr,
        )
    print(f"wrote {writer.rows_written} rows to {args.output}", file=sys.stderr)
    if signum is not None:
        print(f"stopped by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum
    return EXIT_SENSOR_FAILED if failed else 0
