"""``threedarm imu-calibrate`` and ``--imu-calibration``: a recording of still poses in, a
file of corrections out, and the tracked positions of a session with the same sensors'
datasheet errors much closer to the truth with it than without (and, without it, with the
session's own self-calibration)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.cli_runner import threedarm


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("imu")
    for args in (
        ("--movement", "imu_poses", "-o", "poses.csv"),
        ("--movement", "free", "--duration", "50", "-o", "free.csv"),
    ):
        r = threedarm("simulate", *args, "--seed", "5", "--realistic", "imu", cwd=d)
        assert r.returncode == 0, r.stderr
    return d


def wrist_cm(d: Path, out: str) -> float:
    r = threedarm("evaluate", out, "free.truth.csv", "--from", "10", "--json", "e.json", cwd=d)
    assert r.returncode == 0, r.stderr
    return float(json.loads((d / "e.json").read_text())["joints"]["wrist"]["mean_cm"])


def test_the_calibration_file_makes_tracking_with_datasheet_errors_accurate(folder: Path) -> None:
    r = threedarm("imu-calibrate", "poses.csv", "-o", "imu.json", cwd=folder)
    assert r.returncode == 0, r.stderr
    assert "upper: 1" in r.stdout and "lower: 1" in r.stdout  # 1x poses each
    doc = json.loads((folder / "imu.json").read_text())
    assert doc["format"] == "threedarm-imu-calibration/1" and set(doc["sensors"]) == {
        "upper",
        "lower",
    }
    runs = (
        (("--no-self-calibration",), "raw.csv"),
        (("--imu-calibration", "imu.json"), "cal.csv"),
        ((), "self.csv"),
    )
    for args, out in runs:
        r = threedarm("process", "free.csv", "-o", out, *args, cwd=folder)
        assert r.returncode == 0, r.stderr
    raw, cal = wrist_cm(folder, "raw.csv"), wrist_cm(folder, "cal.csv")
    assert cal < 0.8 and cal < 0.4 * raw, (raw, cal)
    # Without the file the session's own motion finds the errors (accelerometer and gyro
    # self-calibration), and OUT.json says so.
    own = wrist_cm(folder, "self.csv")
    assert own < 0.8 and own < 0.4 * raw, (raw, own)
    meta = json.loads((folder / "self.json").read_text())
    assert meta["accel_self_calibration"]["upper"]["applied"]
    assert "accel_self_calibration" not in json.loads((folder / "raw.json").read_text())
    # Sensors corrected by the file are not self-calibrated again.
    cal_meta = json.loads((folder / "cal.json").read_text())["accel_self_calibration"]
    assert "IMU calibration" in cal_meta["upper"]["reason"]


def test_the_sidecar_key_is_applied_as_the_option_is(folder: Path) -> None:
    if not (folder / "imu.json").is_file():
        assert threedarm("imu-calibrate", "poses.csv", "-o", "imu.json", cwd=folder).returncode == 0
    sidecar = json.loads((folder / "free.json").read_text())
    sidecar["imu_calibration"] = json.loads((folder / "imu.json").read_text())["sensors"]
    (folder / "free2.json").write_text(json.dumps(sidecar))
    (folder / "free2.csv").write_bytes((folder / "free.csv").read_bytes())
    r = threedarm("process", "free2.csv", "-o", "side.csv", cwd=folder)
    assert r.returncode == 0, r.stderr
    r = threedarm(
        "process", "free.csv", "-o", "opt.csv", "--imu-calibration", "imu.json", cwd=folder
    )
    assert r.returncode == 0, r.stderr
    a = np.loadtxt(folder / "side.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(folder / "opt.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(a, b)


def test_a_recording_without_poses_is_refused_with_the_reason(folder: Path) -> None:
    r = threedarm("imu-calibrate", "free.csv", "-o", "x.json", cwd=folder)
    assert r.returncode == 1
    assert "free.csv: sensor" in r.stderr and "still poses found" in r.stderr
    assert "Traceback" not in r.stderr and not (folder / "x.json").exists()


def test_a_bad_calibration_file_is_named(folder: Path) -> None:
    (folder / "bad.json").write_text('{"format": "threedarm-imu-calibration/1", "sensors": 3}')
    r = threedarm("process", "free.csv", "-o", "o.csv", "--imu-calibration", "bad.json", cwd=folder)
    assert r.returncode == 1 and "bad.json" in r.stderr and "Traceback" not in r.stderr
