"""Unit quaternions: the one place where the convention is written down.

Convention (tested in ``tests/core/test_quaternion.py`` against SciPy):

* Order is **scalar first**: ``q = [w, x, y, z]``, arrays of shape ``(..., 4)``.
* Products are **Hamilton** products: ``i*j = k``.
* ``q_AB`` is the orientation of frame B relative to frame A: it takes coordinates of a
  vector in B to coordinates in A, ``v_A = q_AB ⊗ (0, v_B) ⊗ q_AB*``. Its rotation matrix
  ``R(q_AB)`` does the same, ``v_A = R @ v_B``. This is SciPy's
  ``Rotation.from_quat(q, scalar_first=True).apply``.
* Composition: ``q_AC = q_AB ⊗ q_BC``.
* Kinematics with a gyroscope reading ``ω_B`` (rad/s, in the moving frame B):
  ``dq_AB/dt = ½ q_AB ⊗ (0, ω_B)``.

All functions broadcast over leading dimensions and use float64.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

IDENTITY: Array = np.array([1.0, 0.0, 0.0, 0.0])


#: From this many rows on, :func:`multiply` and :func:`rotate` run compiled row loops
#: (``quaternion_rows``, bit-identical); shorter arrays stay in numpy (no numba import).
ROWS_COMPILED = 4096


def _rows(a: Array, b: Array, b_len: int) -> int | None:
    """The row count N when ``a`` is (N, 4) or (4,) and ``b`` (N, b_len) or (b_len,) with
    N ≥ ``ROWS_COMPILED`` (the compiled loops' shapes); otherwise None."""
    if a.ndim > 2 or b.ndim > 2 or b.shape[-1] != b_len:
        return None
    na = a.shape[0] if a.ndim == 2 else 1
    nb = b.shape[0] if b.ndim == 2 else 1
    n = max(na, nb)
    if n < ROWS_COMPILED or (na != n and na != 1) or (nb != n and nb != 1):
        return None
    if a.ndim + b.ndim < 3:  # both single: numpy's result would have no row axis
        return None
    return n


def _as_rows(a: Array, b: Array, b_len: int) -> tuple[Array, Array]:
    c = np.ascontiguousarray
    return c(a.reshape(-1, 4)), c(b.reshape(-1, b_len))


def as_quat(q: ArrayLike) -> Array:
    """Return ``q`` as a float64 array whose last axis has length 4."""
    a = np.asarray(q, dtype=np.float64)
    if a.shape[-1:] != (4,):
        raise ValueError(f"quaternion arrays need a last axis of length 4, got shape {a.shape}")
    return a


def normalize(q: ArrayLike) -> Array:
    """Unit quaternion(s) ``q / |q|``; raises ``ValueError`` on a zero or non-finite norm."""
    a = as_quat(q)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n == 0.0):
        raise ValueError("cannot normalise a zero or non-finite quaternion")
    out: Array = a / n
    return out


def multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q``, shapes ``(..., 4)`` broadcast together."""
    a, b = as_quat(p), as_quat(q)
    rows = _rows(a, b, 4)
    if rows is not None:
        from threedarm_gui.core.quaternion_rows import multiply_rows

        out = np.empty((rows, 4))
        multiply_rows(*_as_rows(a, b, 4), out)
        return out
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> Array:
    """Conjugate ``q*`` (the inverse of a unit quaternion): ``q_BA = q_AB*``."""
    a = as_quat(q).copy()
    a[..., 1:] *= -1.0
    return a


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors: ``v_A = q_AB ⊗ v_B ⊗ q_AB*``; ``q`` (..., 4), ``v`` (..., 3)."""
    a = as_quat(q)
    vec = np.asarray(v, dtype=np.float64)
    rows = _rows(a, vec, 3)
    if rows is not None:
        from threedarm_gui.core.quaternion_rows import rotate_rows

        res = np.empty((rows, 3))
        rotate_rows(*_as_rows(a, vec, 3), res)
        return res
    w = a[..., :1]
    u = a[..., 1:]
    t = 2.0 * np.cross(u, vec)
    out: Array = vec + w * t + np.cross(u, t)
    return out


def to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix ``R`` with ``v_A = R @ v_B`` for ``q_AB``; shape (..., 3, 3).

    Element (1, 2) is ``2(yz − wx)``: the thesis's eq. 2.28/B.2 has a sign error there.
    """
    w, x, y, z = np.moveaxis(normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(r: ArrayLike) -> Array:
    """Quaternion (w ≥ 0) of rotation matrix/matrices ``r`` (..., 3, 3), Shepperd's method."""
    m = np.asarray(r, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices need shape (..., 3, 3), got {m.shape}")
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    tr = flat[:, 0, 0] + flat[:, 1, 1] + flat[:, 2, 2]
    # Per matrix, the largest of the trace and the diagonal picks the stable formula
    # (the first one on ties, as argmax does); each group is computed as a whole.
    k = np.argmax(np.stack([tr, flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]], axis=1), axis=1)
    for branch in range(4):
        sel = np.flatnonzero(k == branch)
        if sel.size == 0:
            continue
        a = flat[sel]

        def e(i: int, j: int, a: Array = a) -> Array:
            return a[:, i, j]

        if branch == 0:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            q = [0.25 * s, (e(2, 1) - e(1, 2)) / s, (e(0, 2) - e(2, 0)) / s,
                 (e(1, 0) - e(0, 1)) / s]  # fmt: skip
        elif branch == 1:
            s = 2.0 * np.sqrt(1.0 + e(0, 0) - e(1, 1) - e(2, 2))
            q = [(e(2, 1) - e(1, 2)) / s, 0.25 * s, (e(0, 1) + e(1, 0)) / s,
                 (e(0, 2) + e(2, 0)) / s]  # fmt: skip
        elif branch == 2:
            s = 2.0 * np.sqrt(1.0 + e(1, 1) - e(0, 0) - e(2, 2))
            q = [(e(0, 2) - e(2, 0)) / s, (e(0, 1) + e(1, 0)) / s, 0.25 * s,
                 (e(1, 2) + e(2, 1)) / s]  # fmt: skip
        else:
            s = 2.0 * np.sqrt(1.0 + e(2, 2) - e(0, 0) - e(1, 1))
            q = [(e(1, 0) - e(0, 1)) / s, (e(0, 2) + e(2, 0)) / s, (e(1, 2) + e(2, 1)) / s,
                 0.25 * s]  # fmt: skip
        out[sel] = np.stack(q, axis=1)
    out = normalize(out)
    out[out[:, 0] < 0] *= -1.0
    res: Array = out.reshape((*m.shape[:-2], 4))
    return res


def from_rotvec(rv: ArrayLike) -> Array:
    """Quaternion of rotation vector(s) ``rv`` (axis × angle in rad), shape (..., 3)."""
    v = np.asarray(rv, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x/2)/x → 1/2 as x → 0; the series keeps small rotations exact to float precision.
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), k * v], axis=-1)


def to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector(s) (rad) of ``q``, the shorter way round (angle ≤ π)."""
    a = normalize(q)
    a = np.where(a[..., :1] < 0, -a, a)
    s = np.linalg.norm(a[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, a[..., :1])
    safe = np.where(s < 1e-12, 1.0, s)
    k = np.where(s < 1e-12, 2.0, angle / safe)
    out: Array = k * a[..., 1:]
    return out


def from_axis_angle(axis: ArrayLike, angle_rad: ArrayLike) -> Array:
    """Quaternion of a rotation by ``angle_rad`` about unit ``axis`` (3,)."""
    ax = np.asarray(axis, dtype=np.float64)
    ax = ax / np.linalg.norm(ax)
    ang = np.asarray(angle_rad, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * ax], axis=-1)


def shortest_arc(a: ArrayLike, b: ArrayLike) -> Array:
    """The unit quaternion (4,) of the least rotation taking direction ``a`` (3,) onto ``b``
    (3,); the identity when they are parallel (antiparallel: undefined, also the identity)."""
    u = np.asarray(a, dtype=np.float64)
    v = np.asarray(b, dtype=np.float64)
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    axis = np.cross(u, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return IDENTITY.copy()
    return from_axis_angle(axis / s, math.atan2(s, float(u @ v)))


def angle_between(p: ArrayLike, q: ArrayLike) -> Array:
    """Rotation angle (rad, 0..π) of ``p* ⊗ q``; ``q`` and ``−q`` are the same rotation."""
    rel = multiply(conjugate(normalize(p)), normalize(q))
    # atan2 keeps full precision for tiny angles, where arccos of the dot product does not.
    out: Array = 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))
    return out


def align_hemisphere(q: ArrayLike, reference: ArrayLike) -> Array:
    """Return ``q`` or ``−q``, whichever lies on the side of ``reference`` (dot ≥ 0)."""
    a, r = as_quat(q), as_quat(reference)
    sign = np.where(np.sum(a * r, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    out: Array = a * sign
    return out


def average(q: ArrayLike, weights: ArrayLike | None = None) -> Array:
    """Markley's average of unit quaternions ``q`` (N, 4): the principal eigenvector.

    Insensitive to the sign of each sample (q ≡ −q), unlike the thesis's plain mean (3.5).
    """
    a = normalize(np.atleast_2d(as_quat(q)))
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=np.float64)
    m = (a * w[:, None]).T @ a
    vals, vecs = np.linalg.eigh(m)
    out: Array = vecs[:, int(np.argmax(vals))]
    return out if out[0] >= 0 else -out


def slerp(p: ArrayLike, q: ArrayLike, t: ArrayLike) -> Array:
    """Spherical interpolation from ``p`` (t=0) to ``q`` (t=1) along the shorter arc."""
    a, b = normalize(p), align_hemisphere(normalize(q), normalize(p))
    rel = multiply(conjugate(a), b)
    tt = np.asarray(t, dtype=np.float64)[..., None]
    return multiply(a, from_rotvec(tt * to_rotvec(rel)))
