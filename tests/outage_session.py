"""A simulated session file with an outage of the forearm sensor, for the tests of what
files do with outages."""

from __future__ import annotations

from pathlib import Path

from tests.cli_runner import threedarm


def write_forearm_outage_session(
    d: Path, outage_s: tuple[float, float], duration_s: float, seed: int, name: str = "g.csv"
) -> Path:
    """``d/name``: ``threedarm simulate --movement free`` of ``duration_s`` with no forearm
    samples in ``outage_s`` (s), with its sidecar."""
    from threedarm_gui.core.samples import SensorStream
    from threedarm_gui.storage import Session, read_session, write_session

    r = threedarm("simulate", "--movement", "free", "--duration", f"{duration_s:g}",
                  "--seed", str(seed), "-o", "s.csv", cwd=d)  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = read_session(d / "s.csv")
    lo = s.streams["lower"]
    keep = (lo.t < outage_s[0]) | (lo.t > outage_s[1])
    streams = dict(s.streams)
    streams["lower"] = SensorStream(lo.t[keep], lo.acc[keep], lo.gyr[keep], lo.mag[keep])
    path = d / name
    write_session(path, Session(path=path, streams=streams, meta=s.meta))
    return path
