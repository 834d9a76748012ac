"""``threedarm simulate`` writes a valid session, sidecar and truth file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from threedarm_gui.cli.main import main
from threedarm_gui.sim.truth_io import HEADER, read_truth, write_truth
from threedarm_gui.storage import read_session


def run(tmp: Path, *extra: str, name: str = "s") -> Path:
    out = tmp / f"{name}.csv"
    assert main(["simulate", "-o", str(out), *extra]) == 0
    return out


def test_protocol_session_sidecar_and_truth(tmp_path: Path) -> None:
    out = run(
        tmp_path,
        "--movement",
        "protocol",
        "--seed",
        "3",
        "--mounting",
        "random",
        "--magnetic-disturbance",
        "--packet-loss",
        "0.02",
        "--side",
        "left",
    )
    session = read_session(out)
    assert set(session.streams) == {"upper", "lower"}
    lines = out.read_text().splitlines()
    assert lines[0].startswith("t,sensor,ax,ay,az,gx,gy,gz,mx,my,mz")
    t = np.array([float(r.split(",")[0]) for r in lines[1:]])
    assert np.all(np.diff(t) >= 0)  # rows in time order across sensors
    kept = len(lines[1:]) / (2 * 4350)  # 43.5 s at 100 Hz per sensor
    assert kept == pytest.approx(0.98, abs=0.01)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["format"] == "threedarm-session/1"
    assert meta["side"] == "left"
    assert meta["upper_length_m"] == 0.30 and meta["lower_length_m"] == 0.35
    sim = meta["simulated"]
    assert sim["seed"] == 3
    assert len(sim["mounting"]["upper"]) == 4 and sim["mounting"]["upper"] != [1, 0, 0, 0]
    assert len(sim["sensors"]["disturbances"]) == 2
    truth_file = tmp_path / "s.truth.csv"
    assert truth_file.read_text().splitlines()[0] == HEADER
    truth = read_truth(truth_file)
    assert len(truth) == 4351  # 43.5 s at 100 Hz, both ends
    np.testing.assert_allclose(np.diff(truth.t), 0.01, atol=1e-6)
    assert set(truth.phase) == {"still", "moving"}
    assert np.min(truth.wrist[:, 1]) == pytest.approx(-0.65, abs=0.01)  # left arm, to the left


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    args = ("--movement", "free", "--duration", "70", "--seed", "9", "--rate", "50")
    a = run(tmp_path, *args, name="a")
    b = run(tmp_path, *args, name="b")
    c = run(tmp_path, "--movement", "free", "--duration", "70", "--seed", "10", name="c")
    assert a.read_bytes() == b.read_bytes()
    assert (tmp_path / "a.truth.csv").read_bytes() == (tmp_path / "b.truth.csv").read_bytes()
    assert a.read_bytes() != c.read_bytes()
    truth = read_truth(tmp_path / "a.truth.csv")  # written in two chunks: no duplicate row
    assert len(truth) == 3501 and np.all(np.diff(truth.t) > 0)


def test_noise_none_gives_exact_readings(tmp_path: Path) -> None:
    out = run(tmp_path, "--movement", "still", "--noise", "none", "--sway", "0")
    s = read_session(out).streams["upper"]
    np.testing.assert_allclose(s.acc, np.tile([0.0, 0.0, 9.81], (len(s), 1)), atol=1e-6)
    np.testing.assert_array_equal(s.t, np.arange(1001) / 100.0)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--mounting", "1,0,0;1,0,0,0"), "4 numbers"),
        (("--packet-loss", "1.5"), "packet-loss"),
        (("--upper-length", "-1"), "upper-length"),
        (("--shoulder-motion", "50"), "shoulder-motion"),
    ],
)
def test_bad_arguments_fail_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: tuple[str, ...], needle: str
) -> None:
    assert main(["simulate", "-o", str(tmp_path / "x.csv"), *args]) == 1
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not (tmp_path / "x.csv").exists()


def test_read_truth_roundtrip_and_errors(tmp_path: Path) -> None:
    out = run(tmp_path, "--movement", "test1", "--noise", "none")
    truth = read_truth(tmp_path / "s.truth.csv")
    again = tmp_path / "again.truth.csv"
    write_truth(again, truth)
    assert again.read_bytes() == (tmp_path / "s.truth.csv").read_bytes()
    bad = tmp_path / "bad.truth.csv"
    text = (tmp_path / "s.truth.csv").read_text().splitlines()
    bad.write_text("\n".join([text[0], text[1], text[2].replace(",", ",x", 1)]) + "\n")
    with pytest.raises(ValueError, match=r"bad.truth.csv:3"):
        read_truth(bad)
    assert out.exists()


def test_shoulder_motion_moves_the_accelerometers_after_the_still_pose(tmp_path: Path) -> None:
    common = ("--movement", "free", "--duration", "20", "--still", "5", "--sway", "0")
    fixed = read_session(run(tmp_path, *common, name="fixed"))
    moving_path = run(tmp_path, *common, "--shoulder-motion", "2", name="moving")
    moving = read_session(moving_path)
    assert moving.meta["simulated"]["shoulder_rms_m"] == 0.02
    a, b = fixed.streams["upper"], moving.streams["upper"]
    still = a.t < 5.0
    np.testing.assert_array_equal(a.acc[still], b.acc[still])  # the still pose stays still
    assert np.max(np.abs(a.acc[~still] - b.acc[~still])) > 0.05
    np.testing.assert_array_equal(a.gyr, b.gyr)
