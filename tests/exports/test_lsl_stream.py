"""``threedarm stream`` received by a pylsl inlet in this test: the XDF MoCap metadata as
declared, the samples complete and in order (equal to ``threedarm process``'s rows), and
timestamps at the samples' measurement times in the LSL clock."""

from __future__ import annotations

import re
import subprocess
import sys
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.cli_runner import ENTRY, threedarm
from threedarm_gui.core.joint_angles import joint_angles

pylsl = pytest.importorskip("pylsl", reason="pylsl (pip install pylsl) is needed")

EXPECTED_CHANNELS = [
    ("ELBOW_X", "PositionX", "meters", "upper_arm"),
    ("ELBOW_Y", "PositionY", "meters", "upper_arm"),
    ("ELBOW_Z", "PositionZ", "meters", "upper_arm"),
    ("WRIST_X", "PositionX", "meters", "forearm"),
    ("WRIST_Y", "PositionY", "meters", "forearm"),
    ("WRIST_Z", "PositionZ", "meters", "forearm"),
    *[(f"UPPER_ARM_{c}", f"Orientation{c}", "normalized", "upper_arm") for c in "ABCD"],
    *[(f"FOREARM_{c}", f"Orientation{c}", "normalized", "forearm") for c in "ABCD"],
    ("shoulder_plane_deg", "JointAngle", "degrees", "shoulder"),
    ("shoulder_elevation_deg", "JointAngle", "degrees", "shoulder"),
    ("shoulder_rotation_deg", "JointAngle", "degrees", "shoulder"),
    ("elbow_flexion_deg", "JointAngle", "degrees", "elbow"),
    ("elbow_carrying_deg", "JointAngle", "degrees", "elbow"),
    ("forearm_pronation_deg", "JointAngle", "degrees", "forearm"),
    ("shoulder_flexion_deg", "JointAngle", "degrees", "shoulder"),
    ("shoulder_abduction_deg", "JointAngle", "degrees", "shoulder"),
    ("upper_arm_inclination_deg", "JointAngle", "degrees", "upper_arm"),
]
OURS_COLUMNS = [
    "elbow_x", "elbow_y", "elbow_z", "wrist_x", "wrist_y", "wrist_z",
    "qu_w", "qu_x", "qu_y", "qu_z", "ql_w", "ql_x", "ql_y", "ql_z",
]  # fmt: skip


@pytest.fixture(scope="module")
def short_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("lsl")
    r = threedarm("simulate", "--movement", "flexpron", "--duration", "7", "--still", "3",
                  "--seed", "4", "-o", "s.csv", cwd=d)  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = threedarm("process", "s.csv", "--still", "3", "-o", "out.csv", cwd=d)
    assert r.returncode == 0, r.stderr
    return d


@pytest.mark.slow  # a 7 s session streamed in real time
def test_a_pylsl_inlet_receives_the_tracked_arm(short_session: Path) -> None:
    source_id = f"threedarm-test-{uuid.uuid4()}"
    proc = subprocess.Popen(
        [sys.executable, "-c", ENTRY, "stream", "s.csv", "--still", "3", "--source-id",
         source_id, "--wait-for-consumer", "30"],
        cwd=short_session, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        found = pylsl.resolve_byprop("source_id", source_id, timeout=30)
        assert found, "the stream was not found on the network"
        inlet = pylsl.StreamInlet(found[0], max_buflen=60)
        info = inlet.info(timeout=10)
        inlet.open_stream(timeout=10)
        correction = inlet.time_correction(timeout=10)  # same host: about 0
        values: list[list[float]] = []
        stamps: list[float] = []
        received_at: list[float] = []
        while proc.poll() is None:
            chunk, ts = inlet.pull_chunk(timeout=0.005)
            now = pylsl.local_clock()
            values += chunk
            stamps += ts
            received_at += [now] * len(ts)
        while True:  # what was still in flight when the stream ended
            chunk, ts = inlet.pull_chunk(timeout=0.5)
            if not ts:
                break
            values += chunk
            stamps += ts
            received_at += [pylsl.local_clock()] * len(ts)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]

    # Metadata, read from the XML the inlet got (not from our module).
    root = ET.fromstring(info.as_xml())
    assert root.findtext("type") == "MoCap"
    assert int(root.findtext("channel_count")) == len(EXPECTED_CHANNELS)
    assert float(root.findtext("nominal_srate")) == pytest.approx(100.0, rel=1e-2)
    channels = [
        (c.findtext("label"), c.findtext("type"), c.findtext("unit"), c.findtext("object"))
        for c in root.find("desc/channels")
    ]
    assert channels == EXPECTED_CHANNELS
    assert [m.findtext("label") for m in root.find("desc/setup/markers")] == [
        "SHOULDER", "ELBOW", "WRIST",
    ]  # fmt: skip
    assert root.findtext("desc/acquisition/manufacturer") == "3DArm"
    lag = float(root.findtext("desc/acquisition/compensated_lag"))
    assert 0.0 < lag < 0.05

    # Samples: complete, in order, and the arm the batch tracker sees. Not to the digit: the
    # live path holds the forearm sample when the source delivers late (a loaded machine),
    # where the batch path interpolates, and the filter remembers; its still pose also sees
    # only the still samples. So: the same arm within a few cm and degrees, row by row.
    ours = pd.read_csv(short_session / "out.csv")
    assert len(stamps) >= 0.999 * len(ours), (len(stamps), len(ours))
    ts = np.asarray(stamps) + correction
    assert np.all(np.diff(ts) > 0)
    got = np.asarray(values)
    batch = ours[OURS_COLUMNS].to_numpy()[: len(got)]
    pos_err = np.linalg.norm((got[:, :6] - batch[:, :6]).reshape(-1, 2, 3), axis=2).max(axis=1)
    angles = joint_angles(batch[:, 6:10], batch[:, 10:14], side="right")
    flex_err = np.abs(got[:, 14 + 3] - angles.elbow_flexion)
    print(
        f"\nLSL vs batch rows: position difference p50 {np.median(pos_err) * 1000:.1f} mm, "
        f"p99 {np.percentile(pos_err, 99) * 1000:.1f} mm, max {pos_err.max() * 1000:.1f} mm; "
        f"elbow flexion max {flex_err.max():.2f} deg"
    )
    assert np.median(pos_err) < 0.005
    assert np.percentile(pos_err, 99) < 0.02
    # A held forearm sample is a transient of a few cm (5.6 cm seen on a loaded machine).
    assert pos_err.max() < 0.10
    assert flex_err.max() < 5.0
    assert np.max(np.abs(np.linalg.norm(got[:, 6:10], axis=1) - 1.0)) < 1e-5

    # Timestamps: the LSL time at which each sample was measured, by the replay clock the
    # command announced ("session time Y s = LSL time X s"), never later than its arrival.
    m = re.search(r"session time ([\d.]+) s = LSL time ([\d.]+) s", out)
    assert m, out
    y, x = float(m.group(1)), float(m.group(2))
    sample_times = x + (ours["t"].to_numpy()[: len(ts)] - y)
    err_ms = np.abs(ts - sample_times) * 1000.0
    print(f"\nLSL: {len(ts)}/{len(ours)} samples, |timestamp - sample time| max "
          f"{err_ms.max():.3f} ms; {out.strip().splitlines()[-1]}")  # fmt: skip
    assert err_ms.max() < 10.0
    assert np.all(ts <= np.asarray(received_at) + correction + 1e-3)


def test_stream_needs_one_source(tmp_path: Path) -> None:
    r = threedarm("stream", cwd=tmp_path)
    assert r.returncode == 1
    assert "session file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
