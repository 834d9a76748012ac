"""Compiling ahead in a child process: it fills numba's on-disk cache, so the app's own
tracker then loads every kernel instead of compiling it (checked in an empty cache)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from threedarm_gui.tracking import kernel_warmup

PROBE = """
import json
from threedarm_gui.core import arm_ekf, interp_rows
from threedarm_gui.core.warmup import compile_tracking_kernels
compile_tracking_kernels()
out = {}
kernels = {
    name: getattr(arm_ekf, name)
    for name in ("ekf_step", "ekf_run", "rederive_magnetic_references", "first_hard_iron_solution")
}
kernels["interp_columns"] = interp_rows.interp_columns  # a long session's pairing
from threedarm_gui.core import quaternion_rows
kernels["integrate_rows"] = quaternion_rows.integrate_rows  # a file's gyro integration
for name, kernel in kernels.items():
    st = kernel.stats
    out[name] = [sum(st.cache_hits.values()), sum(st.cache_misses.values())]
print(json.dumps(out))
"""


def _probe(env: dict[str, str]) -> dict[str, list[int]]:
    run = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stderr[-2000:]
    result: dict[str, list[int]] = json.loads(run.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.timeout(900)
def test_the_child_fills_the_cache_the_app_then_loads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))  # empty: as on a fresh install
    env = dict(os.environ)
    warm = kernel_warmup.KernelWarmup()
    assert warm.wait(600), "the compile-ahead child did not end"
    assert warm.is_ready()
    assert any(cache.rglob("*.nbi")), "the child wrote no cache index"
    for name, (hits, misses) in _probe(env).items():
        assert hits >= 1 and misses == 0, (name, hits, misses)


def test_one_warmup_per_process() -> None:
    first = kernel_warmup.shared_warmup()
    assert kernel_warmup.shared_warmup() is first  # later windows reuse the running child
