"""The compiled row loops give the numpy expressions' results bit for bit, and the
Shepperd conversion of many matrices at once gives the one-matrix-at-a-time result."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt

N = qt.ROWS_COMPILED + 1000


def _numpy_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)  # fmt: skip


def _numpy_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(
        np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))
    )


@pytest.fixture
def data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    q = rng.normal(size=(N, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[:10] = np.nan
    q[10:20, 1:] = 0.0
    q[20:30] *= -0.0
    p = rng.normal(size=(N, 4)) * 3.0
    v = rng.normal(size=(N, 3)) * 10.0
    v[30:40] = -0.0
    return p, q, v


def test_compiled_multiply_and_rotate_are_bit_identical(data) -> None:  # type: ignore[no-untyped-def]
    p, q, v = data
    assert _same_bits(qt.multiply(p, q), _numpy_multiply(p, q))
    assert _same_bits(qt.multiply(p[0], q), _numpy_multiply(p[0], q))
    assert _same_bits(qt.multiply(p, q[:1]), _numpy_multiply(p, q[:1]))
    assert _same_bits(qt.rotate(q, v), _numpy_rotate(q, v))
    down = np.array([0.0, 0.0, -0.3])
    assert _same_bits(qt.rotate(q, down), _numpy_rotate(q, down))
    assert _same_bits(qt.rotate(q[3], v), _numpy_rotate(q[3], v))
    assert _same_bits(qt.rotate(q[::2], v[::2]), _numpy_rotate(q[::2], v[::2]))
    # Shapes the loops do not take still go through numpy.
    q3 = q[: 2 * 2100].reshape(2, 2100, 4)
    assert _same_bits(qt.rotate(q3, down), _numpy_rotate(q3, down))


def test_from_matrix_of_many_equals_one_at_a_time() -> None:
    rng = np.random.default_rng(2)
    q = rng.normal(size=(3000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    r = qt.to_matrix(q)
    # Every branch of Shepperd's method, and ties between the diagonal entries.
    r = np.concatenate([r, [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]),
                            np.diag([-1.0, -1, 1]), np.diag([-1.0, -1, -1])]])  # fmt: skip
    many = qt.from_matrix(r)
    one = np.array([qt.from_matrix(m) for m in r])
    assert _same_bits(many, one)
    assert np.allclose(np.abs(np.sum(many[:3000] * q, axis=1)), 1.0)


def test_the_compiled_gyro_integration_is_the_product_of_the_steps() -> None:
    from threedarm_gui.core.swing_calibration.phases import integrate_gyro

    rng = np.random.default_rng(5)
    gyr = rng.normal(scale=3.0, size=(3000, 3))
    got = integrate_gyro(gyr, 0.01)
    steps = qt.from_rotvec(0.5 * (gyr[1:] + gyr[:-1]) * 0.01)
    q = np.array(qt.IDENTITY)
    want = [q]
    for step in steps:  # one product at a time, in numpy
        q = qt.multiply(q, step)
        q = q / np.linalg.norm(q)
        want.append(q)
    assert np.abs(got - np.array(want)).max() < 1e-12
    assert np.array_equal(got[0], qt.IDENTITY)
    # A constant rate about one axis: the angle grows linearly.
    spin = integrate_gyro(np.tile([0.0, 0.0, 1.5], (101, 1)), 0.01)
    assert np.allclose(2.0 * np.arctan2(spin[:, 3], spin[:, 0]), 1.5 * 0.01 * np.arange(101))
    assert integrate_gyro(np.zeros((1, 3)), 0.01).tolist() == [list(qt.IDENTITY)]
