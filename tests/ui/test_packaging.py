"""Build the one-folder app with PyInstaller and start it headless (slow: minutes; the build
runs in the background from the start of the session, see ``tests/packaging_build.py``)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from tests import packaging_build
from threedarm_gui.storage import read_session


@pytest.mark.slow
@pytest.mark.packaging
@pytest.mark.timeout(1800)
def test_pyinstaller_build_runs_the_headless_demo(tmp_path: Path) -> None:
    # The build was started when this test was collected (tests/packaging_build.py).
    build = packaging_build.start()
    if build is None:
        pytest.skip("PyInstaller is not installed (it is in the `test` extra)")
    rc, log, took_s = build.wait(timeout_s=1500)
    assert rc == 0, log
    print(f"PyInstaller build: {took_s:.0f} s")
    app = build.dist / "threedarm" / "threedarm-gui"
    assert app.is_file()

    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["QT_QPA_PLATFORM"] = "offscreen"
    env["HOME"] = str(tmp_path / "home")  # the app's settings and log stay out of the user's
    rec = tmp_path / "rec"
    run = subprocess.run(
        # The first start compiles the kernels (a minute or more on a loaded machine).
        [str(app), "--demo", "--record", str(rec), "--duration", "2", "--time-scale", "4",
         "--timeout", "400"],
        capture_output=True, text=True, timeout=500, env=env, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    csv = Path(run.stdout.strip().splitlines()[-1])
    assert csv.parent == rec and csv.is_file()
    session = read_session(csv)
    for sensor in ("upper", "lower"):
        assert 190 <= len(session.streams[sensor]) <= 202  # 2 s at 100 Hz
    meta = json.loads(csv.with_suffix(".json").read_text())
    assert meta["complete"] is True and meta["calibration"]["method"] == "aligned"
    assert meta["subject_code"] == "DEMO"
    # The compiled kernels were cached (the package ships its sources, which numba's cache
    # needs), so later starts load them instead of compiling again.
    cached = list(build.dist.rglob("*.nbi")) + list((tmp_path / "home").rglob("*.nbi"))
    assert any("arm_ekf" in p.name for p in cached), cached
    cli = subprocess.run(
        [str(app.parent / "threedarm"), "--version"], capture_output=True, text=True, check=False
    )
    assert cli.returncode == 0 and "threedarm" in cli.stdout
