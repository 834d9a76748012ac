"""The magnetometer's field gates once the hard iron is known come from the sensor's own
noise in the still pose: a quiet sensor rejects what a magnetised object near the workspace
does to the field, a noisy one keeps the fixed gates."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from threedarm_gui.core.arm_ekf import (
    GATE_SIGMAS,
    MIN_GATE_DIP_RAD,
    MIN_GATE_NORM,
    ArmEkfParams,
    calibration_vector,
)
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.ekf_layout import Calib
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.still_pose import align_from_still_pose
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.sim.simulate import SimResult


def _session(seed: int, realism: Realism | None = None, **sensors: float) -> SimResult:
    return simulate(
        SimConfig(
            movement=MovementSpec(kind="free"), duration_s=70.0, seed=seed,
            realism=realism or Realism(),
            sensors=dataclasses.replace(SensorModel(), **sensors),
        )
    )  # fmt: skip


def _aligned(res: SimResult) -> BodyCalibration:
    c = res.config
    return align_from_still_pose(
        res.streams, upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m
    )


def test_the_still_pose_measures_the_field_noise_and_sets_the_gates() -> None:
    quiet = _aligned(_session(1))  # the simulator's 0.3 µT per axis
    noisy = _aligned(_session(1, mag_noise_ut=1.5))
    for cal, per_axis in ((quiet, 0.3), (noisy, 1.5)):
        for sensor in ("upper", "lower"):
            norm = getattr(cal, f"mag_norm_{sensor}_uT")
            # |m| varies by the noise along the field; the dip by the noise across it.
            assert getattr(cal, f"mag_norm_std_{sensor}_uT") == pytest.approx(per_axis, rel=0.2)
            dip_std = getattr(cal, f"mag_dip_std_{sensor}_rad")
            assert dip_std == pytest.approx(per_axis / norm, rel=0.25)
    v = calibration_vector(quiet)
    for k, sensor in enumerate(("upper", "lower")):
        expected = (
            GATE_SIGMAS
            * getattr(quiet, f"mag_norm_std_{sensor}_uT")
            / getattr(quiet, f"mag_norm_{sensor}_uT")
        )
        assert v[Calib.GATE_NORM + k] == pytest.approx(max(MIN_GATE_NORM, expected))
        assert v[Calib.GATE_DIP + k] >= MIN_GATE_DIP_RAD
    fixed = ArmEkfParams()
    # The quiet sensors gate tighter than the fixed gates, the noisy ones not (min in the
    # kernel: never wider than the fixed ones).
    assert calibration_vector(quiet)[Calib.GATE_NORM] < fixed.mag_norm_tolerance_calibrated
    assert calibration_vector(quiet)[Calib.GATE_DIP] < fixed.mag_dip_tolerance_calibrated_rad
    assert calibration_vector(noisy)[Calib.GATE_NORM] > fixed.mag_norm_tolerance_calibrated


def test_the_noise_is_kept_in_the_calibration_json_and_old_files_read_without() -> None:
    cal = _aligned(_session(2))
    d = json.loads(json.dumps(cal.to_json()))
    back = BodyCalibration.from_json(d)
    for sensor in ("upper", "lower"):
        for key in (f"mag_norm_std_{sensor}_uT", f"mag_dip_std_{sensor}_rad"):
            assert getattr(back, key) == pytest.approx(getattr(cal, key), rel=1e-12)
    for key in [k for k in d if "_std_" in k]:
        del d[key]
    old = BodyCalibration.from_json(d)  # saved before the noise was kept
    assert math.isnan(old.mag_norm_std_upper_uT)
    v = calibration_vector(old)
    assert np.all(v[Calib.GATE_NORM : Calib.GATE_NORM + 2] == 0.0)  # the fixed gates


def _elbow_error_cm(res: SimResult, cal: BodyCalibration) -> float:
    c = res.config
    out = process_session(
        res.streams,
        TrackerConfig(
            upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m, calibration=cal
        ),
    )
    assert res.truth is not None
    truth = res.truth.at(out.t)
    sel = truth.phase == "moving"
    return float(np.linalg.norm(out.elbow[sel] - truth.elbow[sel], axis=1).mean() * 100)


def test_a_magnetised_object_near_the_workspace_moves_the_arm_less() -> None:
    # Seeds outside the accuracy benchmark's: the dipole's field passes the fixed gates and
    # turns the upper arm's heading; the noise-sized gates keep most of it out.
    gated, fixed = [], []
    for seed in (201, 202, 203, 204, 205):
        res = _session(seed, Realism(("dipole",)))
        cal = _aligned(res)
        gated.append(_elbow_error_cm(res, cal))
        unknown = dataclasses.replace(
            cal, mag_norm_std_upper_uT=math.nan, mag_norm_std_lower_uT=math.nan
        )
        fixed.append(_elbow_error_cm(res, unknown))
    # Measured: 0.25 against 0.29 cm (each seed better or equal within 0.01 cm).
    assert np.mean(gated) < 0.9 * np.mean(fixed), (gated, fixed)


def test_a_segment_settling_after_a_coast_takes_the_fixed_gates() -> None:
    """After an outage the restarted heading is degrees off: the tight gates would keep out
    fields that correct more than they disturb (the 5 s gap benchmark's recovery)."""
    from threedarm_gui.core.arm_ekf import _known_iron_gates
    from threedarm_gui.core.ekf_layout import N_AUX_TOTAL, Aux

    params = ArmEkfParams().vector(100.0)
    aux = np.zeros(N_AUX_TOTAL)
    aux[Aux.GATE_NORM : Aux.GATE_NORM + 2] = 0.01
    aux[Aux.GATE_DIP : Aux.GATE_DIP + 2] = math.radians(0.5)
    aux[Aux.SINCE_FIX : Aux.SINCE_FIX + 2] = (-1.0, 0.5)  # upper tracking, forearm settling
    fixed = ArmEkfParams()
    assert _known_iron_gates(aux, params, 0) == pytest.approx((0.01, math.radians(0.5)))
    assert _known_iron_gates(aux, params, 1) == pytest.approx(
        (fixed.mag_norm_tolerance_calibrated, fixed.mag_dip_tolerance_calibrated_rad)
    )


def test_the_swing_calibration_measures_the_field_spread_on_the_raw_samples() -> None:
    from threedarm_gui.core.swing_calibration import calibrate_swing

    res = simulate(SimConfig(movement=MovementSpec(kind="swing"), seed=3))
    cal = calibrate_swing(res.streams).calibration
    assert cal is not None
    for name in ("upper", "lower"):
        # The simulator's magnetometer noise is 0.3 µT per axis: about that on the norm (an
        # interpolated grid would have given less).
        assert 0.2 < getattr(cal, f"mag_norm_std_{name}_uT") < 0.45
        assert 0.0 < getattr(cal, f"mag_dip_std_{name}_rad") < math.radians(1.0)
    back = BodyCalibration.from_json(json.loads(json.dumps(cal.to_json())))
    assert back.mag_norm_std_upper_uT == pytest.approx(cal.mag_norm_std_upper_uT)
