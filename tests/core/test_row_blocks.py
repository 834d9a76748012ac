"""Row blocks: the slices cover every row once, and the batch kinematics computed in
blocks equal the one-piece computation bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core import row_blocks
from threedarm_gui.core.kinematics import elbow_flexion_deg, joint_positions, shoulder_elevation_deg
from threedarm_gui.core.row_blocks import row_blocks as blocks


@pytest.mark.parametrize("n", [0, 1, 10, 20, 21, 29, 30, 31, 95])
def test_blocks_cover_the_rows_in_order_with_no_short_tail(n: int) -> None:
    parts = list(blocks(n, 10))
    assert np.array_equal(np.concatenate([np.arange(n)[s] for s in parts]), np.arange(n))
    sizes = [s.stop - s.start for s in parts]
    assert all(k == 10 for k in sizes[:-1])
    assert sizes[-1] <= 20 and (sizes[-1] > 10 or len(parts) == 1)


def test_batch_kinematics_in_blocks_equal_the_one_piece_values(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from threedarm_gui.core.pipeline import TrackerConfig, process_session
    from threedarm_gui.sim import MovementSpec, SimConfig, simulate

    cfg = SimConfig(movement=MovementSpec(kind="free"), duration_s=60.0, seed=2)
    streams = simulate(cfg, with_truth=False).streams
    # Blocks of 2000 rows: numpy's expressions there, the compiled row loops on the whole.
    monkeypatch.setattr(row_blocks, "BLOCK_ROWS", 2000)
    r = process_session(streams, TrackerConfig())
    assert len(list(blocks(len(r)))) > 1
    lu, ll = r.calibration.upper_length_m, r.calibration.lower_length_m
    elbow, wrist = joint_positions(r.q_upper, r.q_lower, lu, ll)
    assert np.array_equal(r.elbow, elbow)
    assert np.array_equal(r.wrist, wrist)
    assert np.array_equal(r.elbow_flexion_deg, elbow_flexion_deg(r.q_upper, r.q_lower))
    assert np.array_equal(r.shoulder_elevation_deg, shoulder_elevation_deg(r.q_upper))
