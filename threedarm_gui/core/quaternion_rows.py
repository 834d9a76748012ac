"""Compiled row loops for :mod:`threedarm_gui.core.quaternion` on long arrays.

The same arithmetic as the numpy expressions there, operation for operation and in the
same order (no fast-math, so no reassociation or fused multiply-add): the results are
bit-identical, one pass over the rows instead of a dozen (N, 3) temporaries. ``quaternion``
uses them for arrays of many rows only, so short calls do not import numba.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.jit import jit

Array = NDArray[np.float64]


@jit
def multiply_rows(p: Array, q: Array, out: Array) -> None:
    """``out[i] = p[i] ⊗ q[i]`` for (N, 4) arrays; a (1, 4) ``p`` or ``q`` is broadcast."""
    for i in range(out.shape[0]):
        a = i if p.shape[0] > 1 else 0
        b = i if q.shape[0] > 1 else 0
        w1, x1, y1, z1 = p[a, 0], p[a, 1], p[a, 2], p[a, 3]
        w2, x2, y2, z2 = q[b, 0], q[b, 1], q[b, 2], q[b, 3]
        out[i, 0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        out[i, 1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
        out[i, 2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
        out[i, 3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2


@jit
def rotate_rows(q: Array, v: Array, out: Array) -> None:
    """``out[i] = q[i] ⊗ v[i] ⊗ q[i]*`` for (N, 4) ``q`` and (N, 3) ``v`` (either may have
    one row, broadcast): ``t = 2 u × v``, ``out = v + w t + u × t``."""
    for i in range(out.shape[0]):
        a = i if q.shape[0] > 1 else 0
        b = i if v.shape[0] > 1 else 0
        w, x, y, z = q[a, 0], q[a, 1], q[a, 2], q[a, 3]
        v0, v1, v2 = v[b, 0], v[b, 1], v[b, 2]
        t0 = 2.0 * (y * v2 - z * v1)
        t1 = 2.0 * (z * v0 - x * v2)
        t2 = 2.0 * (x * v1 - y * v0)
        out[i, 0] = v0 + w * t0 + (y * t2 - z * t1)
        out[i, 1] = v1 + w * t1 + (z * t0 - x * t2)
        out[i, 2] = v2 + w * t2 + (x * t1 - y * t0)


@jit
def integrate_rows(steps: Array, out: Array) -> None:
    """``out[0] = 1``, ``out[k + 1] = normalize(out[k] ⊗ steps[k])`` for (N, 4) ``steps``
    and an (N + 1, 4) ``out`` (the loop of ``swing_calibration.phases.integrate_gyro``)."""
    w, x, y, z = 1.0, 0.0, 0.0, 0.0
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = w, x, y, z
    for k in range(steps.shape[0]):
        b0, b1, b2, b3 = steps[k, 0], steps[k, 1], steps[k, 2], steps[k, 3]
        w, x, y, z = (
            w * b0 - x * b1 - y * b2 - z * b3,
            w * b1 + x * b0 + y * b3 - z * b2,
            w * b2 - x * b3 + y * b0 + z * b1,
            w * b3 + x * b2 - y * b1 + z * b0,
        )
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2], out[k + 1, 3] = w, x, y, z
