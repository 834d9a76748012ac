"""The heading fix after an outage, during free movement with realistic BLE outages: every
fix the gates let through must be near the truth (a wrong one is held for seconds)."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core.ekf_layout import Aux, State
from threedarm_gui.core.pipeline import TrackerConfig, _EkfRunner, _rate_from, pair_streams
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate


def fix_errors_deg(seed: int) -> list[float]:
    """The angle (deg) between each segment's state right after each heading fix and the
    truth, over 80 s of free movement with the realistic outages (fast arm movement: the
    elbow's acceleration is large over the fixes' windows)."""
    res = simulate(
        SimConfig(
            movement=MovementSpec(kind="free", free_speed=1.5),
            duration_s=90.0,
            seed=seed,
            realism=Realism(("outages",)),
        )
    )
    cfg = tracking_setup(res.streams, TrackerConfig()).config
    ps = pair_streams(res.streams["upper"], res.streams["lower"], cfg.max_interp_s)
    runner = _EkfRunner(cfg.calibration, cfg.ekf_params(), _rate_from(ps.t[:200]))
    out: list[float] = []
    for i in range(len(ps.t)):
        lost = [runner.aux[Aux.HEADING_LOST + k] > 0.5 for k in range(2)]
        runner.step(
            float(ps.t[i]),
            (ps.acc_u[i], ps.gyr_u[i], ps.mag_u[i]),
            (ps.acc_l[i], ps.gyr_l[i], ps.mag_l[i]),
        )
        for k, o in enumerate((State.Q_U, State.Q_L)):
            if lost[k] and runner.aux[Aux.HEADING_LOST + k] < 0.5 and ps.t[i] > 10.0:
                truth = res.truth.at(ps.t[i : i + 1])
                q_true = (truth.q_upper_gb if k == 0 else truth.q_lower_gb)[0]
                dot = abs(float(np.dot(runner.x[o : o + 4], q_true)))
                out.append(float(np.degrees(2.0 * np.arccos(min(1.0, dot)))))
    return out


@pytest.mark.parametrize("seed", [302, 305, 306])
def test_every_accepted_fix_is_near_the_truth(seed: int) -> None:
    errs = fix_errors_deg(seed)
    assert len(errs) >= 5, errs
    assert max(errs) < 20.0, sorted(errs)[-5:]
