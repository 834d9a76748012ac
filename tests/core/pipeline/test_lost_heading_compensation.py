"""While the forearm's heading is lost after an outage, the elbow's acceleration is still
removed from the forearm's reading when the coast left that heading near (turned with the
predicted heading it leaves about |a|·δ, left in all of |a|), and left in otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core import arm_ekf
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.ekf_layout import Aux, Calib, Param, State

G_UP = np.array([0.0, 0.0, 9.81])  # specific force of gravity, GB (m/s²)


def _heading_block(q: np.ndarray, sigma_rad: float) -> np.ndarray:
    """A 4×4 covariance with heading standard deviation ``sigma_rad`` only."""
    u = np.array([-q[3], -q[2], q[1], q[0]])
    return (0.5 * sigma_rad) ** 2 * np.outer(u, u)


def _compensated_forearm(sigma_rad: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A straight arm swinging about the shoulder at 4 rad/s, the forearm sensor 20 cm
    below the elbow; its heading lost after a coast (``sigma_rad`` its uncertainty), the
    upper arm's known. Returns the compensated forearm reading and the true gravity in the
    forearm frame (m/s²), and the acceleration recorded as left in."""
    params = arm_ekf.ArmEkfParams().vector(100.0)
    calib = np.zeros(arm_ekf.N_CALIB)
    calib[Calib.ELBOW : Calib.ELBOW + 3] = (0.0, 0.0, -0.3)
    calib[Calib.R_L : Calib.R_L + 3] = (0.0, 0.0, -0.2)
    q = qt.from_axis_angle([0.0, 1.0, 0.0], np.radians(50.0))  # both segments, GB
    x = np.concatenate([q, q])
    p = np.zeros((arm_ekf.N_STATE, arm_ekf.N_STATE))
    o = State.Q_L
    p[o : o + 4, o : o + 4] = _heading_block(q, sigma_rad)
    aux = np.zeros(arm_ekf.N_AUX_TOTAL)
    w = np.array([0.0, 4.0, 0.0])  # rad/s, segment frames (the same: the elbow straight)
    aux[Aux.PREV_OK] = aux[Aux.PREV_OK + 1] = 1.0
    aux[Aux.PREV_W : Aux.PREV_W + 3] = w
    aux[Aux.PREV_W + 3 : Aux.PREV_W + 6] = w
    aux[Aux.HEADING_LOST + 1] = 1.0
    aux[Aux.SINCE_COAST + 1] = 0.1
    aux[Aux.SINCE_COAST] = np.inf
    assert params[Param.COMPENSATE] > 0.5
    # Constant rate: the sensor's acceleration is centripetal, toward the shoulder.
    r_sensor = np.array([0.0, 0.0, -0.5])  # segment frame, from the shoulder
    acc_gb = qt.rotate(q, np.cross(w, np.cross(w, r_sensor)))
    gravity_l = qt.rotate(qt.conjugate(q), G_UP)
    f = gravity_l + qt.rotate(qt.conjugate(q), acc_gb)
    wt = tuple(float(v) for v in w)
    ft = tuple(float(v) for v in f)
    _, f_l = arm_ekf._compensate_motion(x, p, aux, calib, params, 0.01, wt, wt, ft, ft, True, True)
    return np.array(f_l), gravity_l, float(aux[Aux.ELBOW_ACC_LEFT])


@pytest.mark.parametrize("sigma_deg", [2.0, 20.0])
def test_a_near_lost_heading_still_removes_the_elbows_acceleration(sigma_deg: float) -> None:
    f_l, gravity, left = _compensated_forearm(np.radians(sigma_deg))
    # The forearm's state holds its true orientation here, so all of it is removed.
    np.testing.assert_allclose(f_l, gravity, atol=1e-9)
    elbow_acc = 16.0 * 0.3  # |ω|² · 0.3 m
    assert left == pytest.approx(elbow_acc * np.radians(sigma_deg), rel=1e-6)


def test_a_heading_lost_far_leaves_the_elbows_acceleration_in() -> None:
    f_l, gravity, left = _compensated_forearm(np.radians(60.0))
    elbow_acc = 16.0 * 0.3
    # The forearm's own centripetal part (|ω|² · 0.2 m) is removed, the elbow's is not.
    assert np.linalg.norm(f_l - gravity) == pytest.approx(elbow_acc, rel=1e-6)
    assert left == pytest.approx(elbow_acc, rel=1e-6)
