"""The compiled tuple primitives of the EKF agree with the reference quaternion module."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from threedarm_gui.core import ekf_math as em
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.triad import triad_quaternion

rng = np.random.default_rng(3)
Q = Rotation.random(40, random_state=8).as_quat(scalar_first=True)


def test_products_rotations_and_exponential() -> None:
    for i in range(0, 40, 2):
        a, b, v = Q[i], Q[i + 1], rng.normal(size=3)
        np.testing.assert_allclose(em.q_mul(tuple(a), tuple(b)), qt.multiply(a, b), atol=1e-14)
        np.testing.assert_allclose(em.q_rotate(tuple(a), tuple(v)), qt.rotate(a, v), atol=1e-12)
        np.testing.assert_allclose(
            em.q_rotate_inv(tuple(a), tuple(v)), qt.rotate(qt.conjugate(a), v), atol=1e-12
        )
        w = rng.normal(size=3)
        np.testing.assert_allclose(em.q_exp(tuple(w), 0.01), qt.from_rotvec(w * 0.01), atol=1e-14)


def test_triad_and_axes() -> None:
    for q in Q:
        f = qt.rotate(qt.conjugate(q), [0, 0, 9.81])
        m = qt.rotate(qt.conjugate(q), [0, 20, -44])
        assert (
            qt.angle_between(np.array(em.triad(tuple(f), tuple(m))), triad_quaternion(f, m)) < 1e-7
        )
        r = qt.to_matrix(q)
        np.testing.assert_allclose(em.y_axis(tuple(q)), r[:, 1], atol=1e-12)
        np.testing.assert_allclose(em.z_axis(tuple(q)), r[:, 2], atol=1e-12)


def test_xi_outer_product_identity_used_for_process_noise() -> None:
    from threedarm_gui.core.arm_ekf import _xi

    for q in Q[:10]:
        xi = _xi(q)
        np.testing.assert_allclose(xi @ xi.T, np.eye(4) - np.outer(q, q), atol=1e-12)
