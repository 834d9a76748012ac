"""The filters on the BROAD dev trials (skipped when the shared data are absent)."""

from __future__ import annotations

import numpy as np
import pytest

from threedarm_gui.core.filters import estimate_orientation
from threedarm_gui.core.orientation_metrics import broad_errors


@pytest.mark.parametrize(
    ("trial", "max_total", "max_incl"),
    [
        ("10_undisturbed_slow_translation_A", 1.6, 0.4),
        ("32_disturbed_attached_magnet_1cm", 3.5, 0.7),
    ],
)
def test_default_filter_error_is_small(  # type: ignore[no-untyped-def]
    trial: str, max_total: float, max_incl: float, broad
) -> None:
    ts, gyr, acc, mag, ref, mov = broad(trial)
    e = broad_errors(estimate_orientation("3darm", ts, gyr, acc, mag), ref, mov)
    assert e.total_deg < max_total, e
    assert e.inclination_deg < max_incl, e


def test_vqf_wrapper_reproduces_readme_means(broad, broad_names) -> None:  # type: ignore[no-untyped-def]
    # README of broad-dev: VQF 2.1.2 real-time 9D 3.06 / 0.67, offline 9D 2.44 / 0.50.
    rt, off = [], []
    for name in broad_names:
        ts, gyr, acc, mag, ref, mov = broad(name)
        e = broad_errors(estimate_orientation("vqf", ts, gyr, acc, mag), ref, mov)
        rt.append((e.total_deg, e.inclination_deg))
        e = broad_errors(estimate_orientation("vqf-offline", ts, gyr, acc, mag), ref, mov)
        off.append((e.total_deg, e.inclination_deg))
    assert len(rt) == 8
    np.testing.assert_allclose(np.mean(rt, axis=0), [3.06, 0.67], atol=0.05)
    np.testing.assert_allclose(np.mean(off, axis=0), [2.44, 0.50], atol=0.05)


def test_vqf_quaternion_is_sensor_to_earth_not_conjugate(broad) -> None:  # type: ignore[no-untyped-def]
    ts, gyr, acc, mag, ref, mov = broad("10_undisturbed_slow_translation_A")
    q = estimate_orientation("vqf", ts, gyr, acc, mag)
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    assert broad_errors(q, ref, mov).total_deg < 3.0
    assert broad_errors(conj, ref, mov).total_deg > 10.0
