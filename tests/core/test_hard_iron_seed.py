"""A file's hard irons found before tracking, and what the tracker does with them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tests.stream_cuts import cut
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.hard_iron_seed import first_hard_iron, hard_iron_seeded_config
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, SimConfig, simulate
from threedarm_gui.sim.simulate import ArmSimulator

CFG = SimConfig(movement=MovementSpec(kind="free"), duration_s=45.0, seed=1)
PARAMS = ArmEkfParams()


@pytest.fixture(scope="module")
def session():
    return simulate(CFG)


def aligned_config(streams: dict[str, SensorStream]) -> TrackerConfig:
    cal = align_from_still_pose(
        streams, upper_length_m=CFG.upper_length_m, lower_length_m=CFG.lower_length_m
    )
    return TrackerConfig(
        upper_length_m=CFG.upper_length_m, lower_length_m=CFG.lower_length_m,
        calibration=cal, smooth_outages=False,
    )  # fmt: skip


def test_the_first_fit_finds_each_sensors_hard_iron(session) -> None:
    cal = aligned_config(session.streams).calibration
    assert cal is not None
    for ch in ArmSimulator(CFG).channels:
        h = first_hard_iron(session.streams[ch.name], cal, ch.name, PARAMS)
        assert h is not None
        assert np.abs(h - ch.constants.hard_iron).max() < 0.2, (ch.name, h)


def test_no_fit_without_spread_or_with_a_wrong_field_norm(session) -> None:
    cal = aligned_config(session.streams).calibration
    assert cal is not None
    upper = session.streams["upper"]
    norm = cal.mag_norm_upper_uT
    still = upper.until(upper.t[0] + 9.0)
    assert first_hard_iron(still, cal, "upper", PARAMS) is None
    far = dataclasses.replace(cal, mag_norm_upper_uT=3.0 * norm)  # radius far from |B|
    assert first_hard_iron(upper, far, "upper", PARAMS) is None
    unknown = dataclasses.replace(cal, mag_norm_upper_uT=float("nan"))
    assert first_hard_iron(upper, unknown, "upper", PARAMS) is None


def test_the_file_path_seeds_the_calibration_and_the_sidecar_keeps_it(session) -> None:
    cfg = tracking_setup(session.streams, TrackerConfig()).config
    cal = cfg.calibration
    assert cal is not None and cal.hard_iron_upper_uT is not None
    assert cal.hard_iron_lower_uT is not None
    back = BodyCalibration.from_json(json.loads(json.dumps(cal.to_json())))
    np.testing.assert_array_equal(back.hard_iron_upper_uT, cal.hard_iron_upper_uT)
    np.testing.assert_array_equal(back.hard_iron_lower_uT, cal.hard_iron_lower_uT)
    # The per-sensor comparison filters do not use it.
    assert hard_iron_seeded_config(session.streams, TrackerConfig(filter="vqf")).calibration is None


@pytest.mark.parametrize("settle_from_gravity", [False, True])
def test_an_early_outage_restarts_the_heading_with_the_seeded_hard_iron(
    session, settle_from_gravity: bool
) -> None:
    """The forearm sensor drops out at the start of the movement, before the tracker's own
    sphere fit has a solution: without the seed the restart finds a field that fails its
    gates and keeps the coasted heading. With the inclination from TRIAD while it settles
    (``settle_tilt_from_gravity`` off) it then stays degrees off for many seconds; from
    gravity alone the elbow constraint pulls it back, with or without the seed."""
    streams = dict(session.streams)
    streams["lower"] = cut(streams["lower"], 11.0, 12.5)
    ekf = dataclasses.replace(PARAMS, settle_tilt_from_gravity=settle_from_gravity)
    raw = dataclasses.replace(aligned_config(streams), ekf=ekf)
    seeded = hard_iron_seeded_config(streams, raw)
    assert seeded.calibration.hard_iron_lower_uT is not None
    errs = []
    for cfg in (raw, seeded):
        out = process_session(streams, cfg)
        sel = (out.t >= 15.5) & (out.t < 22.5)
        truth = session.truth.at(out.t[sel])
        dot = np.abs(np.sum(out.q_lower[sel] * truth.q_lower_gb, axis=1))
        errs.append(float(np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0))).mean()))
    if settle_from_gravity:
        assert max(errs) < 1.0, errs
    else:
        assert errs[1] < 2.0 and errs[0] > 3.0 * errs[1], errs
