"""``threedarm record``: headless recording from two Bluetooth LE IMUs into a session file.

Writes ``NAME.csv`` in the session format (columns ``t,sensor,ax..mz`` plus ``seq``, the
sample index on the device's time line, and ``gap``, 1 on the first sample after a link
gap) and ``NAME.json`` with the devices, counters and gaps. Exit status 0 when both
sensors streamed to the end, 3 when a sensor failed mid-way (the file holds everything
that arrived), 1 on a user error (with a one-line reason).
"""

from __future__ import annotations

import argparse
import asyncio
import datetime
import math
import sys
from pathlib import Path
from typing import IO, Any

from threedarm_gui.cli.main import UserError
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample

COLUMNS = ("t", "sensor", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz", "seq", "gap")
EXIT_SENSOR_FAILED = 3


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
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


class SessionCsvOut:
    """Streams rows of the session format as samples arrive (rows per sensor in t order).

    Internal writer until the storage layer's streaming writer is used here.
    """

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.rows = 0
        stream.write(",".join(COLUMNS) + "\n")

    def write(self, s: ImuSample) -> None:
        vals = (*s.acc, *s.gyr, *s.mag)
        nums = ",".join("nan" if math.isnan(v) else f"{v:.6g}" for v in vals)
        seq = int(s.extra.get("seq", 0))
        gap = int(s.extra.get("gap", 0))
        self.stream.write(f"{s.t:.6f},{s.sensor},{nums},{seq},{gap}\n")
        self.rows += 1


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


def run(args: argparse.Namespace) -> int:
    from threedarm_gui.devices.base import DeviceState
    from threedarm_gui.devices.ble.discovery import BleDiscovery
    from threedarm_gui.devices.ble.pair_store import remember_pair
    from threedarm_gui.devices.ble.pandlet_profile import ProfileError
    from threedarm_gui.devices.ble.recording import record
    from threedarm_gui.storage.sidecar import write_sidecar

    if not args.duration > 0:
        raise UserError("--duration must be a positive number of seconds")
    if args.output.suffix.lower() != ".csv":
        raise UserError(f"output {args.output} must end in .csv")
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
    except ProfileError as exc:
        raise UserError(str(exc)) from None

    def progress(statuses: dict[str, Any]) -> None:
        if args.quiet:
            return
        parts = [
            f"{s}: {st.state.value} {st.rate_hz:.0f} Hz rx {st.received} lost {st.lost}"
            for s, st in statuses.items()
        ]
        print(f"[{discovery.clock.now():6.1f} s] " + " | ".join(parts), file=sys.stderr)

    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    tmp = args.output.with_name(args.output.name + ".part")
    with tmp.open("w", encoding="utf-8", newline="") as fh:
        out = SessionCsvOut(fh)
        try:
            final = asyncio.run(record(sources, args.duration, out.write, progress))
        except ConnectionError as exc:
            fh.close()
            tmp.unlink(missing_ok=True)
            raise UserError(str(exc)) from None
    tmp.replace(args.output)
    remember_pair(infos)
    meta = {
        "side": args.side,
        "sensors": [UPPER, LOWER],
        "recorded_at": started,
        "source": "threedarm record (Bluetooth LE)",
        "extra_columns": {
            "seq": "sample index on the device time line",
            "gap": "1 = first sample after a link gap",
        },
        "devices": {
            s: {
                "id": i.id,
                "name": i.name,
                "driver": i.driver,
                "rate_hz": sources[s].driver.rate_hz,
                "state": final[s].state.value,
                "message": final[s].message,
                "received": final[s].received,
                "lost": final[s].lost,
                "duplicates": final[s].duplicates,
                "malformed": final[s].malformed,
                "gaps_s": [[round(a, 6), round(b, 6)] for a, b in final[s].gaps],
                "clock_drift_ppm": round(sources[s].aligner.drift * 1e6, 1),
            }
            for s, i in infos.items()
        },
    }
    write_sidecar(args.output, meta)
    failed = [s for s, st in final.items() if st.state == DeviceState.FAILED]
    for s, st in final.items():
        print(
            f"{s}: {infos[s].id} {st.state.value}: {st.received} samples, {st.lost} lost, "
            f"{st.duplicates} duplicates, {st.malformed} malformed, {len(st.gaps)} gaps"
            + (f" ({st.message})" if s in failed else ""),
            file=sys.stderr,
        )
    print(f"wrote {out.rows} rows to {args.output}", file=sys.stderr)
    return EXIT_SENSOR_FAILED if failed else 0
