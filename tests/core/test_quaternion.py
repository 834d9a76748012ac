"""The quaternion convention, checked against SciPy and against its own algebra."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from threedarm_gui.core import quaternion as qt

rng = np.random.default_rng(7)
Q = Rotation.random(200, random_state=1).as_quat(scalar_first=True)
V = rng.normal(size=(200, 3))


def test_rotate_and_matrix_match_scipy() -> None:
    r = Rotation.from_quat(Q, scalar_first=True)
    np.testing.assert_allclose(qt.rotate(Q, V), r.apply(V), atol=1e-12)
    np.testing.assert_allclose(qt.to_matrix(Q), r.as_matrix(), atol=1e-12)


def test_matrix_is_orthogonal_with_determinant_one() -> None:
    m = qt.to_matrix(Q)
    np.testing.assert_allclose(
        m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


def test_product_composes_like_scipy() -> None:
    a, b = Q[:100], Q[100:]
    ref = Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)
    got = qt.multiply(a, b)
    assert np.all(qt.angle_between(got, ref.as_quat(scalar_first=True)) < 1e-7)


def test_hamilton_units() -> None:
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_allclose(qt.multiply(i, j), k)
    np.testing.assert_allclose(qt.multiply(j, k), i)
    np.testing.assert_allclose(qt.multiply(i, i), -qt.IDENTITY)


def test_from_matrix_round_trip_and_rotvec_round_trip() -> None:
    back = qt.from_matrix(qt.to_matrix(Q))
    assert np.all(qt.angle_between(back, Q) < 1e-7)
    rv = qt.to_rotvec(Q)
    np.testing.assert_allclose(
        Rotation.from_rotvec(rv).as_quat(scalar_first=True)
        * np.sign(Q[:, :1])
        * np.sign(qt.from_rotvec(rv)[:, :1]),
        Q,
        atol=1e-9,
    )
    assert np.all(qt.angle_between(qt.from_rotvec(rv), Q) < 1e-7)


def test_kinematics_right_multiplication_uses_body_rate() -> None:
    # Rotating about the body's own x axis after a 90° yaw must turn about the world's y axis.
    q0 = qt.from_axis_angle([0, 0, 1], np.pi / 2)
    w_body = np.array([0.3, 0.0, 0.0])
    q = q0.copy()
    dt = 1e-4
    for _ in range(int(1.0 / dt)):
        q = qt.normalize(q + dt * 0.5 * qt.multiply(q, np.r_[0.0, w_body]))
    expected = qt.multiply(qt.from_axis_angle([0, 1, 0], 0.3), q0)
    assert qt.angle_between(q, expected) < 1e-4


def test_average_ignores_sign_flips() -> None:
    base = qt.from_axis_angle([1, 2, 3], 2.9)
    noise = qt.from_rotvec(rng.normal(scale=0.01, size=(500, 3)))
    samples = qt.multiply(base, noise)
    samples[::2] *= -1.0
    assert qt.angle_between(qt.average(samples), base) < np.deg2rad(0.1)
    # The thesis's plain mean (3.5) fails on the same data.
    plain = samples.mean(axis=0)
    assert np.linalg.norm(plain) < 0.2


def test_normalize_refuses_zero_and_nan() -> None:
    with pytest.raises(ValueError):
        qt.normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        qt.normalize([np.nan, 0.0, 0.0, 1.0])


def test_slerp_midpoint() -> None:
    a = qt.IDENTITY
    b = qt.from_axis_angle([0, 0, 1], 1.0)
    mid = qt.slerp(a, -b, 0.5)
    assert qt.angle_between(mid, qt.from_axis_angle([0, 0, 1], 0.5)) < 1e-12
