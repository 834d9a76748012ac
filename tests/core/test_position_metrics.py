from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core.position_metrics import evaluate_positions, joint_error, resample


def test_joint_error_statistics_in_cm() -> None:
    est = np.zeros((4, 3))
    ref = np.array([[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03], [0.0, 0.0, np.nan]])
    e = joint_error("elbow", est, ref)
    assert e.n == 3
    assert e.mean_cm == pytest.approx(2.0)
    assert e.max_cm == pytest.approx(3.0)
    assert e.std_cm == pytest.approx(np.std([1.0, 2.0, 3.0]))


def test_lag_alignment_recovers_a_known_delay() -> None:
    t = np.arange(0, 10, 0.01)
    path = np.column_stack([np.sin(t), np.cos(2 * t), 0.1 * t])
    t_ref = t + 0.12  # the reference lags by 0.12 s
    errs, lag = evaluate_positions(t, {"wrist": path}, t_ref, {"wrist": path}, max_lag_s=0.3)
    assert lag == pytest.approx(-0.12, abs=0.006)
    assert errs[0].mean_cm < 0.1
    errs0, _ = evaluate_positions(t, {"wrist": path}, t_ref, {"wrist": path})
    assert errs0[0].mean_cm > 5 * errs[0].mean_cm


def test_resample_never_extrapolates() -> None:
    out = resample(np.array([1.0, 2.0]), np.array([[0.0], [1.0]]), np.array([0.5, 1.5, 2.5]))
    assert np.isnan(out[0, 0]) and out[1, 0] == pytest.approx(0.5) and np.isnan(out[2, 0])
