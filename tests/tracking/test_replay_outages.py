"""Replay of a file with an outage shows what ``threedarm process`` writes: the outage
smoothed from both ends, its rows still marked coasting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from tests.cli_runner import threedarm
from tests.outage_session import write_forearm_outage_session
from threedarm_gui.core import pose_layout as col
from threedarm_gui.core.validity import Validity
from threedarm_gui.tracking.replay_data import process_file

OUTAGE_S = (15.0, 16.0)  # the forearm sensor sends nothing


def test_replay_shows_the_smoothed_outage_as_process_writes_it(tmp_path: Path) -> None:
    path = write_forearm_outage_session(tmp_path, OUTAGE_S, duration_s=30.0, seed=5)
    r = threedarm("process", "g.csv", "-o", "out.csv", "--min-valid", "0.5", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    written = pd.read_csv(tmp_path / "out.csv", comment="#")

    replay = process_file(path, "ekf")
    assert len(replay.poses) == len(written)
    wrist = written[["wrist_x", "wrist_y", "wrist_z"]].to_numpy()
    np.testing.assert_allclose(replay.poses[:, col.WRIST], wrist, atol=2e-6)  # CSV rounding
    inside = (written["t"] > OUTAGE_S[0] + 0.05) & (written["t"] < OUTAGE_S[1] - 0.05)
    assert inside.sum() > 50
    assert np.all(replay.validity[inside.to_numpy()] == Validity.COASTING)
    # Smoothed, not held: the coasting forearm moves inside the outage.
    q = replay.poses[inside.to_numpy()][:, col.Q_LOWER]
    turn = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q[0] * q[-1])), 0.0, 1.0)))
    assert turn > 1.0, turn
