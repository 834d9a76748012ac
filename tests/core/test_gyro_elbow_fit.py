"""The forearm gyro's scale and cross-axis errors found against the upper arm's through the
elbow (``core.gyro_elbow_fit``), where the field is not uniform: on the realistic simulator
(datasheet errors, a magnet near the workspace, clock offsets), the checks that keep it off,
and the angles it gives."""

from __future__ import annotations

from types import SimpleNamespace
from typing import cast

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.gyro_elbow_fit import _turns
from threedarm_gui.core.gyro_self_calibration import (
    CHI2_6_P01,
    MODEL_ERROR,
    GyroScaleFit,
    against_elbow,
    fit_gyro_matrix,
    symmetric_disagreement,
    trusted_upper_matrix,
)
from threedarm_gui.core.joint_angles import joint_angles
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.sim.isb_truth import isb_truth
from threedarm_gui.sim.simulate import ArmSimulator

STILL_S = 10.0


def _session(seed: int, effects: tuple[str, ...] = ("imu", "dipole")):  # type: ignore[no-untyped-def]
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=70.0, seed=seed,
        sensors=SensorModel(), realism=Realism(effects),
    )  # fmt: skip
    sim = simulate(cfg)
    streams, _ = accel_corrected_streams(sim.streams, set())
    return cfg, sim, streams


def _symmetric_error(fit: GyroScaleFit, cfg: SimConfig) -> tuple[float, float]:
    """Largest entry of the symmetric part of ``M − T⁻¹`` and of ``T⁻¹ − I`` (fractions):
    the antisymmetric part is the turn between the chips' axes, which the fit, against the
    accelerometer, keeps."""
    true = np.linalg.inv(ArmSimulator(cfg).placements["lower"].gyro_t)
    e = fit.matrix - true
    return float(np.abs(0.5 * (e + e.T)).max()), float(np.abs(true - np.eye(3)).max())


def test_the_turns_of_a_window_are_the_steps_multiplied_in_order() -> None:
    w = np.random.default_rng(1).normal(0.0, 2.0, (4, 51, 3))
    got = _turns(w, 0.01)
    steps = qt.from_rotvec((0.5 * (w[:, 1:] + w[:, :-1]) * 0.01).reshape(-1, 3))
    steps = steps.reshape(4, 50, 4)
    want = np.zeros_like(got)
    want[:, 0, 0] = 1.0
    for i in range(1, 51):
        want[:, i] = qt.multiply(want[:, i - 1], steps[:, i - 1])
    assert np.abs(got - want).max() < 1e-12


def test_near_a_magnet_the_forearm_gyro_is_found_through_the_elbow() -> None:
    cfg, _, streams = _session(109)
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None
    fit = setup.gyro.fits["lower"]
    assert fit.reference == "elbow" and fit.applied, fit.reason
    assert fit.field_reason.startswith("field not uniform")
    err, dev = _symmetric_error(fit, cfg)
    assert err < 0.003 and dev > 0.015, (err, dev)
    js = fit.to_json()
    assert js["reference"] == "elbow" and len(js["point_m"]) == 3
    assert abs(js["lower_time_offset_s"]) < 0.005  # no clock error in this session


def test_the_forearm_clock_offset_is_found_with_it() -> None:
    cfg, _, streams = _session(105, ("imu", "dipole", "clock"))
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None
    fit = setup.gyro.fits["lower"]
    assert fit.reference == "elbow" and fit.applied, fit.reason
    clocks = ArmSimulator(cfg).clocks
    mid = np.array([40.0])
    true = float(clocks["lower"](mid)[0] - clocks["upper"](mid)[0])
    assert abs(true) > 0.01 and abs(fit.lower_time_offset_s - true) < 0.005, (
        fit.lower_time_offset_s, true,
    )  # fmt: skip
    err, _ = _symmetric_error(fit, cfg)
    assert err < 0.005, err


def _lower_field_fit(streams: dict[str, SensorStream], cal: BodyCalibration) -> GyroScaleFit:
    t_still_end = float(streams["upper"].t[0]) + STILL_S
    s = streams["lower"]
    return fit_gyro_matrix(s, cal.gyro_bias_lower_rad_s, t_still_end, STILL_S)


def test_a_forearm_sensor_that_is_not_on_this_arm_is_refused() -> None:
    cfg, _, streams = _session(109)
    _, _, other = _session(108)
    cal = tracking_setup(streams, TrackerConfig(side=cfg.side), self_calibrate=False)
    cal_ = cal.config.calibration
    # Another session's forearm on this session's clock: no elbow joins the two.
    n = min(len(streams["lower"]), len(other["lower"]))
    o = other["lower"]
    foreign = {
        "upper": streams["upper"],
        "lower": SensorStream(streams["lower"].t[:n], o.acc[:n], o.gyr[:n], o.mag[:n]),
    }
    field = _lower_field_fit(foreign, cal_)
    assert field.reason.startswith("field not uniform"), field.reason
    t_still_end = float(streams["upper"].t[0]) + STILL_S
    fit = against_elbow(field, foreign, cal_, np.eye(3), t_still_end, STILL_S)
    assert fit.reference == "elbow" and not fit.applied
    assert fit.reason.startswith("the two segments do not turn as one elbow"), fit.reason
    # With the upper gyro unknown there is no reference: the field's refusal stands.
    assert against_elbow(field, streams, cal_, None, t_still_end, STILL_S) is field


def test_the_upper_gyro_is_a_reference_only_when_it_is_known() -> None:
    cal = cast(BodyCalibration, SimpleNamespace(gyro_matrix_upper=None))
    assert trusted_upper_matrix(cal, None, ()) is None
    assert np.array_equal(trusted_upper_matrix(cal, None, ("upper",)), np.eye(3))  # type: ignore[arg-type]
    m = np.diag([1.02, 0.98, 1.0])
    assert np.array_equal(trusted_upper_matrix(cal, GyroScaleFit(matrix=m, applied=True), ()), m)  # type: ignore[arg-type]
    quiet = GyroScaleFit(reason="no significant scale error (χ² 3.0 < 21.7)")
    assert np.array_equal(trusted_upper_matrix(cal, quiet, ()), np.eye(3))  # type: ignore[arg-type]
    moved = GyroScaleFit(reason="the shoulder did not stay put: …")
    assert trusted_upper_matrix(cal, moved, ()) is None
    given = cast(BodyCalibration, SimpleNamespace(gyro_matrix_upper=m))
    assert np.array_equal(trusted_upper_matrix(given, moved, ()), m)  # type: ignore[arg-type]
    # An upper arm hanging still while the forearm works: its unknown scale error has
    # nothing to act on, so the identity is the reference; one that turned a little is not.
    still = GyroScaleFit(windows=0, reason="too little rotation: 0 windows of 0.1 s above 20 °/s")
    assert np.array_equal(trusted_upper_matrix(cal, still, ()), np.eye(3))  # type: ignore[arg-type]
    some = GyroScaleFit(windows=150, reason="too little rotation: 150 windows of 0.1 s")
    assert trusted_upper_matrix(cal, some, ()) is None


def test_the_disagreement_ignores_the_turn_between_the_chips_and_sees_a_scale() -> None:
    m = np.diag([1.02, 0.99, 1.01]) + 0.004
    std = np.full((3, 3), 0.002)
    turned = Rotation.from_rotvec(np.radians([0.5, -0.4, 0.3])).as_matrix() @ m
    assert symmetric_disagreement(turned, std, m, std) < 1.0  # 0.5° between the axes
    assert float(np.sum(((turned - m) / np.sqrt(2 * std**2 + MODEL_ERROR**2)) ** 2)) > 16.8
    scaled = m @ np.diag([1.02, 1.0, 1.0])  # 2 % more on x: 6 of its standard errors
    assert symmetric_disagreement(scaled, std, m, std) > CHI2_6_P01
    assert symmetric_disagreement(m, std, m, std) == 0.0


def _elbow_flexion_rms(seed: int, elbow: bool, monkeypatch: pytest.MonkeyPatch) -> float:
    import threedarm_gui.core.gyro_self_calibration as gsc

    if not elbow:
        monkeypatch.setattr(gsc, "against_elbow", lambda fit, *a, **k: fit)
    cfg, sim, streams = _session(seed)
    assert sim.truth is not None
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None
    assert setup.gyro.fits["lower"].applied == elbow
    res = process_session(streams, setup.config)
    est = joint_angles(res.q_upper, res.q_lower, cfg.side).as_dict()
    ref = isb_truth(sim.truth.at(res.t), cfg.side, lock_deg=20.0)
    ok = res.t > STILL_S
    err = (est["elbow_flexion"][ok] - ref.elbow_flexion[ok] + 180.0) % 360.0 - 180.0
    return float(np.sqrt(np.mean(err**2)))


def test_a_magnet_near_the_workspace_no_longer_costs_the_elbow_angle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with_elbow = _elbow_flexion_rms(109, True, monkeypatch)
    without = _elbow_flexion_rms(109, False, monkeypatch)
    assert with_elbow < 1.5 and without > 2.0 * with_elbow, (with_elbow, without)


@pytest.mark.parametrize("seed", [203, 215])
def test_a_field_bent_along_a_repeated_path_is_caught_by_the_elbow(seed: int) -> None:
    # Flexion + pronation near a magnet, the upper arm hanging still: the field's norm
    # barely changes along the forearm's path, so the field fit passes its checks, but the
    # field's bend repeats with every flexion and the fit takes it for a scale error. The
    # elbow's fit (the still upper gyro as its reference) disagrees and replaces it. On
    # these two sessions it is clearly closer to the true inverse; on others of the kind
    # the two are about as good (held-out figures in the README).
    cfg = SimConfig(
        movement=MovementSpec(kind="flexpron"), duration_s=70.0, seed=seed,
        sensors=SensorModel(), realism=Realism(("imu", "dipole")),
    )  # fmt: skip
    sim = simulate(cfg)
    streams, _ = accel_corrected_streams(sim.streams, set())
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None
    upper, lower = setup.gyro.fits["upper"], setup.gyro.fits["lower"]
    assert upper.reason.startswith("too little rotation") and upper.windows == 0
    assert lower.applied and lower.reference == "elbow", lower.reason
    assert lower.field_reason.startswith("field fit disagrees with the elbow's")
    cal = setup.config.calibration
    t_still_end = float(min(s.t[0] for s in streams.values())) + STILL_S
    field = fit_gyro_matrix(streams["lower"], cal.gyro_bias_lower_rad_s, t_still_end, STILL_S)
    assert field.applied  # alone, the field fit would have been used
    err_field, _ = _symmetric_error(field, cfg)
    err_elbow, _ = _symmetric_error(lower, cfg)
    assert err_elbow < 0.5 * err_field, (err_elbow, err_field)  # 0.4 % against 1.2-1.5 %
