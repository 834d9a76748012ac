"""Compiling ahead: after ``compile_tracking_kernels`` a fresh process has every kernel that
live tracking, a mid-stream recalibration and a replay call, so none compiles later."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = """
import json
from threedarm_gui.core import arm_ekf
before = {k: len(getattr(arm_ekf, k).signatures) for k in KERNELS}
from threedarm_gui.core.warmup import compile_tracking_kernels
seconds = compile_tracking_kernels()
after = {k: len(getattr(arm_ekf, k).signatures) for k in KERNELS}
print(json.dumps({"before": before, "after": after, "seconds": seconds}))
"""
KERNELS = ("ekf_step", "ekf_run", "rederive_magnetic_references")


def test_compile_ahead_covers_the_live_recalibration_and_batch_kernels() -> None:
    code = f"KERNELS = {KERNELS!r}\n{PROBE}"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(n == 0 for n in got["before"].values()), got  # nothing compiled at import
    assert all(n >= 1 for n in got["after"].values()), got
    assert got["seconds"] > 0
