"""TRIAD and pre-processing against constructed truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.preprocess import FirstOrderLowPass, normalize_vectors
from threedarm_gui.core.triad import triad_matrix, triad_quaternion

B_ENU = np.array([0.0, 20.0, -44.0])  # µT, northern hemisphere: north and down components
UP = np.array([0.0, 0.0, 9.81])


def test_triad_recovers_random_orientations() -> None:
    q_true = Rotation.random(300, random_state=3).as_quat(scalar_first=True)
    acc = qt.rotate(qt.conjugate(q_true), UP)
    mag = qt.rotate(qt.conjugate(q_true), B_ENU)
    q = triad_quaternion(acc, mag)
    assert np.max(qt.angle_between(q, q_true)) < 1e-9
    r = triad_matrix(acc, mag)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_triad_disturbed_field_leaves_inclination_intact() -> None:
    q_true = Rotation.random(50, random_state=4).as_quat(scalar_first=True)
    acc = qt.rotate(qt.conjugate(q_true), UP)
    mag = qt.rotate(qt.conjugate(q_true), B_ENU + np.array([15.0, -5.0, 3.0]))
    q = triad_quaternion(acc, mag)
    up_est = qt.rotate(qt.conjugate(q), [0, 0, 1])
    up_true = qt.rotate(qt.conjugate(q_true), [0, 0, 1])
    np.testing.assert_allclose(up_est, up_true, atol=1e-12)
    assert np.min(qt.angle_between(q, q_true)) > np.deg2rad(1)


def test_thesis_triad_matrix_is_singular() -> None:
    # Eq. 3.9–3.11 of the thesis, kept here to document why it is not used.
    g = normalize_vectors([0.1, 0.2, 9.8])
    m = normalize_vectors([0.0, 20.0, -44.0])
    big_g, big_m = np.cross(g, m), np.cross(m, g)
    thesis = np.column_stack([big_g, big_m, g])
    assert abs(np.linalg.det(thesis)) < 1e-12


def test_triad_refuses_degenerate_input() -> None:
    with pytest.raises(ValueError):
        triad_matrix([0.0, 0.0, 0.0], B_ENU)
    with pytest.raises(ValueError):
        triad_matrix([0.0, 0.0, 9.81], [0.0, 0.0, -40.0])
    with pytest.raises(ValueError):
        triad_matrix([np.nan, 0.0, 9.81], B_ENU)


def test_lowpass_matches_scipy_butterworth() -> None:
    lp = FirstOrderLowPass.design(1.0, 50.0)
    b, a = signal.butter(1, 1.0 / 25.0)
    np.testing.assert_allclose([lp.b0, lp.b1, lp.a1], [b[0], b[1], a[1]], rtol=1e-12)
    x = np.random.default_rng(0).normal(size=500)
    zi = signal.lfilter_zi(b, a) * x[0]
    ref, _ = signal.lfilter(b, a, x, zi=zi)
    np.testing.assert_allclose(lp.apply(x), ref, atol=1e-12)


def test_normalize_uses_euclidean_norm() -> None:
    np.testing.assert_allclose(normalize_vectors([3.0, 4.0, 0.0]), [0.6, 0.8, 0.0])
    with pytest.raises(ValueError):
        normalize_vectors([0.0, 0.0, 0.0])
