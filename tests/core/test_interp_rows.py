"""The compiled pairing interpolation gives ``np.interp``'s values bit for bit, and the
pairing of a long session equals the per-column ``np.interp`` path it replaces."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core import pipeline
from threedarm_gui.core.interp_rows import interp_columns
from threedarm_gui.core.samples import SensorStream


def _reference(x, xp, fp):
    return np.stack([np.interp(x, xp, fp[:, c]) for c in range(fp.shape[1])], axis=1)


@pytest.mark.parametrize("k", [1, 2, 7, 1000])
def test_equals_np_interp_bit_for_bit(k):
    rng = np.random.default_rng(k)
    xp = np.cumsum(rng.uniform(0.001, 0.05, k))
    # Inside, on the samples, before the first and after the last.
    x = np.sort(np.concatenate([
        rng.uniform(xp[0] - 0.1, xp[-1] + 0.1, 3000), xp, [xp[0] - 1.0, xp[-1] + 1.0],
    ]))  # fmt: skip
    fp_all = rng.normal(0.0, 30.0, (k + 5, 3))
    rows = np.sort(rng.choice(k + 5, k, replace=False))  # a subset of the samples
    out = np.empty((x.shape[0], 3))
    interp_columns(x, xp, np.searchsorted(xp, x, side="left"), fp_all, rows, out)
    ref = _reference(x, xp, fp_all[rows])
    assert np.array_equal(out.view(np.int64), ref.view(np.int64))


def test_infinite_values_as_numpy():
    xp = np.array([0.0, 1.0, 2.0, 3.0])
    fp = np.array([[1.0, np.inf, 2.0], [np.inf, np.inf, 2.0], [3.0, 5.0, -np.inf], [4.0, 6.0, 1.0]])
    x = np.linspace(-0.5, 3.5, 41)
    out = np.empty((x.shape[0], 3))
    interp_columns(x, xp, np.searchsorted(xp, x, side="left"), fp, np.arange(4), out)
    ref = _reference(x, xp, fp)
    assert np.array_equal(out, ref, equal_nan=True)


def _stream(t, rng):
    n = t.shape[0]
    acc = rng.normal(0.0, 1.0, (n, 3)) + np.array([0.0, 0.0, 9.81])
    return SensorStream(t, acc, rng.normal(0.0, 0.5, (n, 3)), rng.normal(0.0, 20.0, (n, 3)) + 30)


def test_long_pairing_equals_short_path(monkeypatch):
    """A pairing long enough for the kernel (forearm samples dropped, a bad one, a gap and
    clock jitter) against the same pairing forced onto ``np.interp``."""
    rng = np.random.default_rng(5)
    n = pipeline.INTERP_KERNEL_MIN_ROWS + 5000
    t_u = np.arange(n) * 0.01
    t_l = np.delete(t_u + rng.uniform(-0.004, 0.004, n), np.arange(20000, 20100))
    lower = _stream(t_l, rng)
    lower.gyr[300] = np.nan  # a bad forearm sample: left out of the interpolation
    upper = _stream(t_u, rng)
    fast = pipeline.pair_streams(upper, lower)
    monkeypatch.setattr(pipeline, "INTERP_KERNEL_MIN_ROWS", 10**12)
    slow = pipeline.pair_streams(upper, lower)
    for name in ("acc_l", "gyr_l", "mag_l"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert np.array_equal(a, b, equal_nan=True), name
    assert np.isnan(fast.gyr_l).any() and np.isfinite(fast.gyr_l).any()
