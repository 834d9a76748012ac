"""A segment restarted after an outage from a heading fix (which can be degrees off: the
field near a magnetised object, averaged over the fix's window) must keep the fix's heading
uncertainty while it settles, so that the field and the elbow constraint can pull it back:
the filter's own inclination updates must not pin it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from threedarm_gui.core import arm_ekf
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.ekf_layout import Aux, State
from threedarm_gui.core.pipeline import TrackerConfig, _EkfRunner, _rate_from, pair_streams
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, SimConfig, simulate

FIX_AT_S = 20.0
RESTART_SIGMA_RAD = ArmEkfParams().restart_sigma_rad


@pytest.fixture(scope="module")
def session():
    return simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=25.0, seed=2))


def _heading_variance_after_fix(session, settle: bool) -> list[float]:
    """The forearm's heading variance over 1 s of free movement after a heading fix, as a
    fraction of the fix's; the field refused by the gates (30 % too strong) and the elbow
    constraint off, so nothing measured says anything about the heading."""
    ekf = dataclasses.replace(ArmEkfParams(), settle_tilt_from_gravity=settle, use_constraint=False)
    cfg = tracking_setup(session.streams, TrackerConfig(ekf=ekf)).config
    ps = pair_streams(session.streams["upper"], session.streams["lower"], cfg.max_interp_s)
    runner = _EkfRunner(cfg.calibration, cfg.ekf_params(), _rate_from(ps.t[:200]))

    def step(i: int, mag_scale: float) -> None:
        runner.step(
            float(ps.t[i]),
            (ps.acc_u[i], ps.gyr_u[i], ps.mag_u[i]),
            (ps.acc_l[i], ps.gyr_l[i], mag_scale * ps.mag_l[i]),
        )

    i0 = int(np.searchsorted(ps.t, FIX_AT_S))
    for i in range(i0):
        step(i, 1.0)
    # The state a fix leaves (arm_ekf._reacquire): the forearm's block reset to the restart
    # uncertainty in the tangent space, settling from now on.
    o = State.Q_L
    z = runner.x[o : o + 4].copy()
    v = 0.25 * RESTART_SIGMA_RAD**2
    runner.p[o : o + 4, :] = 0.0
    runner.p[:, o : o + 4] = 0.0
    runner.p[o : o + 4, o : o + 4] = v * (np.eye(4) - np.outer(z, z))
    runner.aux[Aux.TILT_T + 1] = 0.0
    runner.aux[Aux.SINCE_FIX + 1] = 0.0
    runner.aux[Aux.FIX_VAR + 1] = 3.0 * v
    h0 = arm_ekf._heading_variance(runner.x, runner.p, 1)
    out = []
    for i in range(i0, i0 + 100):
        step(i, 1.3)
        out.append(arm_ekf._heading_variance(runner.x, runner.p, 1) / h0)
    return out


def test_the_inclination_updates_leave_a_restarted_heading_uncertain(session) -> None:
    settling = _heading_variance_after_fix(session, True)
    pinning = _heading_variance_after_fix(session, False)
    # From the gravity direction alone the heading keeps the fix's variance (the gyro adds
    # a little); TRIAD's full quaternion with the predicted field carries the predicted
    # heading with a small noise on all four components and pins it at once (to 6 % after
    # one step, 0.1 % after 1 s).
    assert min(settling) > 0.95, min(settling)
    assert pinning[0] < 0.2 and pinning[-1] < 0.01, (pinning[0], pinning[-1])
