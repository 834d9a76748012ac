"""Compiling ahead: after ``compile_tracking_kernels`` a fresh process has every kernel that
live tracking, a mid-stream recalibration and a replay call, so none compiles later."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = """
import importlib, json
def count():
    out = {}
    for k in KERNELS:
        module, name = k.rsplit(".", 1)
        out[k] = len(getattr(importlib.import_module(module), name).signatures)
    return out
before = count()
from threedarm_gui.core.warmup import compile_tracking_kernels
seconds = compile_tracking_kernels()
after = count()
print(json.dumps({"before": before, "after": after, "seconds": seconds}))
"""
KERNELS = (
    *(f"threedarm_gui.core.arm_ekf.{k}" for k in
      ("ekf_step", "ekf_run", "rederive_magnetic_references",
       "first_hard_iron_solution")),
    "threedarm_gui.core.screening._bad_rows",
    "threedarm_gui.core.quaternion_rows.multiply_rows",
    "threedarm_gui.core.quaternion_rows.rotate_rows",
    "threedarm_gui.core.quaternion_rows.integrate_rows",
)  # fmt: skip


def test_compile_ahead_covers_the_live_recalibration_and_batch_kernels() -> None:
    code = f"KERNELS = {KERNELS!r}\n{PROBE}"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(n == 0 for n in got["before"].values()), got  # nothing compiled at import
    assert all(n >= 1 for n in got["after"].values()), got
    assert got["seconds"] > 0
