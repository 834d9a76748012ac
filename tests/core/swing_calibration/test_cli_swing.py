"""``threedarm process --calibration swing`` end to end: simulate with a random mounting,
process, compare OUT.json with the simulator's mounting and the positions with its truth;
each bad execution exits 1 with the advice as one line on stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from threedarm_gui.cli.main import main
from threedarm_gui.core import quaternion as qt

#: What the installed ``threedarm`` console script runs.
ENTRY = "import sys; from threedarm_gui.cli.main import main; sys.exit(main())"
#: Still pose 10 s + swing 3 s + still 5 s: free movement after this (s).
FREE_FROM_S = 18.0


def _simulate(tmp: Path, *extra: str, seed: int = 3, lengths_known: bool = False) -> Path:
    x = tmp / "x.csv"
    args = ["simulate", "--movement", "swing", "--mounting", "random", "--seed", str(seed)]
    assert main([*args, *extra, "-o", str(x)]) == 0
    if not lengths_known:  # a user who did not measure: the swing estimates the lengths
        side = json.loads(x.with_suffix(".json").read_text())
        side.pop("upper_length_m", None)
        side.pop("lower_length_m", None)
        x.with_suffix(".json").write_text(json.dumps(side))
    return x


def _sim_config(x: Path) -> dict:  # type: ignore[type-arg]
    sim: dict = json.loads(x.with_suffix(".json").read_text())["simulated"]  # type: ignore[type-arg]
    return sim


@pytest.mark.parametrize(("seed", "tilt"), [(3, "8"), (5, "-6")])
def test_swing_calibration_from_the_command_line_meets_the_targets(
    tmp_path: Path, seed: int, tilt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    x = _simulate(tmp_path, "--free-after", "--duration", "40", "--swing-tilt", tilt, seed=seed)
    out = tmp_path / "out.csv"
    capsys.readouterr()
    assert main(["process", str(x), "-o", str(out), "--calibration", "swing"]) == 0
    assert "heading not refined" not in capsys.readouterr().out  # the elbow axis was used
    cal = json.loads(out.with_suffix(".json").read_text())
    sim = _sim_config(x)
    assert abs(cal["upper_length_m"] - sim["upper_length_m"]) < 0.005
    assert abs(cal["lower_length_m"] - sim["lower_length_m"]) < 0.005
    for name in ("upper", "lower"):
        err = np.degrees(qt.angle_between(cal[f"{name}_sensor_to_segment"], sim["mounting"][name]))
        assert err < 2.0, (name, err)
    ev = tmp_path / "ev.json"
    truth = x.with_name("x.truth.csv")
    args = ["evaluate", str(out), str(truth), "--from", str(FREE_FROM_S), "--json", str(ev)]
    assert main(args) == 0
    joints = json.loads(ev.read_text())["joints"]
    assert joints["elbow"]["mean_cm"] <= 0.8, joints
    assert joints["wrist"]["mean_cm"] <= 1.2, joints
    capsys.readouterr()


def test_the_lengths_come_from_the_self_calibrated_gyros(tmp_path: Path) -> None:
    """Datasheet gyro scale errors: the lengths OUT.json gives are those of the swing on
    the corrected gyros, and the gyro report says what they were before."""
    args = ("--free-after", "--duration", "80", "--realistic", "imu")
    x = _simulate(tmp_path, *args, seed=312, lengths_known=True)
    sim = json.loads(x.with_suffix(".json").read_text())
    x = _simulate(tmp_path, *args, seed=312)  # the same file, the lengths not given
    out = tmp_path / "out.csv"
    assert main(["process", str(x), "-o", str(out), "--calibration", "swing"]) == 0
    cal = json.loads(out.with_suffix(".json").read_text())
    rep = cal["gyro_self_calibration"]["swing_lengths"]
    assert rep["applied"] is True
    for seg in ("upper", "lower"):
        assert cal[f"{seg}_length_m"] == rep[f"{seg}_length_m_corrected_gyros"]
        after = abs(cal[f"{seg}_length_m"] - sim[f"{seg}_length_m"])
        before = abs(rep[f"{seg}_length_m"] - sim[f"{seg}_length_m"])
        assert after < 0.003 and after < before, (seg, before, after)


def test_given_lengths_are_kept(tmp_path: Path) -> None:
    x = _simulate(tmp_path, lengths_known=True)
    out = tmp_path / "out.csv"
    args = ["process", str(x), "-o", str(out), "--calibration", "swing", "--upper-length", "0.31"]
    assert main(args) == 0
    cal = json.loads(out.with_suffix(".json").read_text())
    assert cal["upper_length_m"] == pytest.approx(0.31)
    assert cal["lower_length_m"] == pytest.approx(_sim_config(x)["lower_length_m"])


BAD = {
    "too small": (["--swing-amplitude", "20"], "too small"),
    "too fast": (["--swing-duration", "0.8"], "too "),
    "too slow to detect": (["--swing-amplitude", "40", "--swing-duration", "10"], "too slow"),
    "elbow bent": (["--swing-elbow", "20"], "elbow"),
    "moved when still": (["--swing-still-sway", "2"], "still"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_execution_exits_1_with_the_advice(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    extra, words = BAD[case]
    x = _simulate(tmp_path, *extra)
    capsys.readouterr()
    rc = main(["process", str(x), "-o", str(tmp_path / "o.csv"), "--calibration", "swing"])
    err = capsys.readouterr().err
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("threedarm process: error: ")
    advice = lines[0].removeprefix("threedarm process: error: ")
    assert words in advice, advice
    assert "[ERR]" not in advice and "limit" not in advice  # plain advice, not the check dump
    assert not (tmp_path / "o.csv").exists()


def test_no_swing_at_all_is_refused_by_the_installed_command(tmp_path: Path) -> None:
    """The real entry point: exit status 1, one line on stderr, no traceback."""
    x = tmp_path / "still.csv"
    assert main(["simulate", "--movement", "still", "--duration", "15", "-o", str(x)]) == 0
    proc = subprocess.run(
        [sys.executable, "-c", ENTRY, "process", str(x), "-o",
         str(tmp_path / "o.csv"), "--calibration", "swing"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert (
        proc.stderr.count("\n") == 1
        and "no swing found" in proc.stderr
        and "did not move" in proc.stderr
    ), proc.stderr
