"""The shared BROAD development trials load without error or warning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from threedarm_gui.storage import read_session

BROAD = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "broad-dev"


def trials() -> list[Path]:
    if not BROAD.is_dir():
        return []
    return sorted(p for p in BROAD.glob("*.csv") if not p.name.endswith(".truth.csv"))


def test_broad_trials_load() -> None:
    files = trials()
    if not files:
        pytest.skip(f"BROAD development data not found at {BROAD}")
    assert len(files) == 8
    for path in files:
        s = read_session(path)
        assert list(s.streams) == ["upper"], path.name
        up = s.stream("upper")
        assert len(up) > 40_000 and s.warnings == [] and s.skipped.total == 0, path.name
        assert np.all(np.diff(up.t) > 0)
        # 285.714 Hz, as the data's README says.
        assert np.median(np.diff(up.t)) == pytest.approx(1 / 285.714, abs=1e-4)
        assert 9.0 < np.median(np.linalg.norm(up.acc, axis=1)) < 10.5
