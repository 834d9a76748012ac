"""A segment restarted after an outage from a heading fix that is degrees off (the field
near a magnetised object, averaged over the fix's window) must be pulled back by what
follows, not held there by the filter's own inclination updates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.sim import MovementSpec, SensorModel, SimConfig, simulate

GAP = (30.0, 31.0)
#: The forearm's field turned about the vertical by this much from the gap's end to
#: ``FIELD_BACK_S`` (norm and dip unchanged, so the field gates pass it): the fix is that
#: far off. Then, to 40 s, the field is 20 % too strong (the gates refuse it), so only the
#: elbow constraint can bring the heading back, as near a magnetised object.
FIX_ERROR_DEG = 10.0
FIELD_BACK_S = 31.8


def _turned_fix(res) -> SensorStream:
    s = res.streams["lower"]
    keep = (s.t < GAP[0]) | (s.t >= GAP[1])
    mag = s.mag.copy()
    w = (s.t >= GAP[1]) & (s.t < FIELD_BACK_S)
    a = np.radians(FIX_ERROR_DEG)
    up = qt.rotate(qt.conjugate(res.truth.at(s.t[w]).q_lower_sensor_enu), [0.0, 0.0, 1.0])
    for i, u in zip(np.flatnonzero(w), up, strict=True):  # about the vertical (Rodrigues)
        m = mag[i]
        mag[i] = m * np.cos(a) + np.cross(u, m) * np.sin(a) + u * (u @ m) * (1 - np.cos(a))
    mag[(s.t >= FIELD_BACK_S) & (s.t < 40.0)] *= 1.2
    return SensorStream(s.t[keep], s.acc[keep], s.gyr[keep], mag[keep],
                        {k: v[keep] for k, v in s.extra.items()})  # fmt: skip


@pytest.fixture(scope="module")
def session():
    # No hard iron: the test turns the Earth's field as the sensor sees it.
    sensors = SensorModel(mag_hard_iron_ut=0.0)
    return simulate(SimConfig(movement=MovementSpec(kind="free"), duration_s=45.0, seed=2,
                              sensors=sensors))  # fmt: skip


def _forearm_azimuth_error_deg(res, out, t0: float, t1: float) -> float:
    sel = (out.t >= t0) & (out.t < t1)
    truth = res.truth.at(out.t[sel])
    est = out.wrist[sel] - out.elbow[sel]
    ref = truth.wrist - truth.elbow
    d = np.arctan2(est[:, 1], est[:, 0]) - np.arctan2(ref[:, 1], ref[:, 0])
    return float(np.degrees(np.abs(np.angle(np.exp(1j * d)))).mean())


def test_a_fix_degrees_off_is_pulled_back_while_the_segment_settles(session) -> None:
    streams = dict(session.streams)
    streams["lower"] = _turned_fix(session)
    errs = {}
    for settle in (True, False):
        ekf = dataclasses.replace(ArmEkfParams(), settle_tilt_from_gravity=settle)
        out = process_session(streams, TrackerConfig(ekf=ekf))
        errs[settle] = _forearm_azimuth_error_deg(session, out, 35.0, 40.0)
    # The inclination updates' TRIAD quaternion carries the predicted heading: during the
    # settling they held the fix (5.5° off, 8 s later); from the gravity direction alone
    # they leave the heading's variance to the elbow constraint, which pulls it back (1°).
    assert errs[False] > 0.4 * FIX_ERROR_DEG, errs
    assert errs[True] < 0.2 * FIX_ERROR_DEG, errs
