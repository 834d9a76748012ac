"""Re-acquiring after a coast: gravity fixes the inclination and leaves the heading's
variance where the coast left it (the outage smoothing weighs the two runs by it)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.stream_cuts import cut
from threedarm_gui.core import arm_ekf
from threedarm_gui.core.ekf_layout import STEP_COAST_L, Aux, Param, State
from threedarm_gui.core.pipeline import TrackerConfig, _EkfRunner, _rate_from, pair_streams
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, SimConfig, simulate


@pytest.mark.parametrize("start_s", [20.0, 30.0])
def test_the_coasted_heading_variance_is_held_until_the_fix(start_s: float) -> None:
    res = simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=40.0, seed=1))
    streams = dict(res.streams)
    streams["lower"] = cut(streams["lower"], start_s, start_s + 1.5)
    cfg = tracking_setup(streams, TrackerConfig()).config
    ps = pair_streams(streams["upper"], streams["lower"], cfg.max_interp_s)
    runner = _EkfRunner(cfg.calibration, cfg.ekf_params(), _rate_from(ps.t[:200]))
    coast_end = np.nan
    lost_rows: list[float] = []
    for i in range(len(ps.t)):
        u = (ps.acc_u[i], ps.gyr_u[i], ps.mag_u[i])
        lo = (ps.acc_l[i], ps.gyr_l[i], ps.mag_l[i])
        flags = runner.step(float(ps.t[i]), u, lo)
        v = arm_ekf._heading_variance(runner.x, runner.p, 1)
        if flags & STEP_COAST_L:
            coast_end = v
        elif runner.aux[Aux.HEADING_LOST + 1] > 0.5 and np.isfinite(coast_end):
            lost_rows.append(v / coast_end)
        elif lost_rows:
            break  # the fix
    # The coast grew the heading variance far beyond a settled one (1.5 s without a gyro).
    assert coast_end > 1e-2, coast_end
    assert len(lost_rows) >= 10
    # Without the hold it fell by orders of magnitude within a few steps of gravity updates.
    assert min(lost_rows) >= 0.9, min(lost_rows)


def test_the_gravity_update_is_one_joint_linearised_update() -> None:
    """The three scalar rows of the up-direction update, applied one after the other, equal
    the joint EKF update linearised once at the predicted state."""
    rng = np.random.default_rng(3)
    params = arm_ekf.ArmEkfParams().vector(100.0)
    aux = np.zeros(arm_ekf.N_AUX_TOTAL)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x = np.concatenate([[1.0, 0.0, 0.0, 0.0], q])
    a = rng.normal(size=(8, 8))
    p = 0.05 * a @ a.T  # large and correlated, as after a coast
    f = np.array([1.0, -2.0, 9.3])
    inflate = 2.5
    x0, p0 = x.copy(), p.copy()
    arm_ekf._gravity_update(x, p, aux, params, 1, (f[0], f[1], f[2]), inflate)

    w, qx, qy, qz = q
    h = np.array(
        [2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), w * w - qx * qx - qy * qy + qz * qz]
    )
    jac = np.zeros((3, 8))
    o = State.Q_L
    jac[0, o : o + 4] = [-2 * qy, 2 * qz, -2 * w, 2 * qx]
    jac[1, o : o + 4] = [2 * qx, 2 * w, 2 * qz, 2 * qy]
    jac[2, o : o + 4] = [2 * w, -2 * qx, -2 * qy, 2 * qz]
    r = (2.0 * params[Param.SIGMA_Q]) ** 2 * inflate
    s = jac @ p0 @ jac.T + r * np.eye(3)
    k = p0 @ jac.T @ np.linalg.inv(s)
    np.testing.assert_allclose(x, x0 + k @ (f / np.linalg.norm(f) - h), atol=1e-12)
    np.testing.assert_allclose(p, p0 - k @ jac @ p0, atol=1e-12)
