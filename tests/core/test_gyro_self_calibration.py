"""The gyro self-calibration (``core.gyro_self_calibration``): a sensor's gyro scale and
cross-axis matrix found from its own magnetometer, on synthetic rotations made here (exact
kinematics with scipy, not the fit's model) and on the realistic simulator; the checks that
keep it off where it cannot be trusted; and the EKF applying the matrix."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.gyro_self_calibration import (
    MODEL_ERROR,
    GyroScaleLimits,
    fit_gyro_matrix,
    self_calibrate_gyros,
)
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate

RATE = 100.0
STILL_S = 10.0
B_ENU = np.array([0.0, 20.0, -43.0])  # µT, a mid-latitude field
T_GYRO = np.array([[1.025, 0.012, -0.008], [-0.015, 0.975, 0.018], [0.006, -0.011, 1.02]])


def _stream(
    *,
    t_gyro: np.ndarray = T_GYRO,
    duration: float = 80.0,
    amplitude: float = 3.0,
    seed: int = 3,
    field_drift_ut: float = 0.0,
) -> SensorStream:
    """A sensor at rest for STILL_S s, then turning (smooth random rates, rad/s); its gyro
    reads ``t_gyro ω + b`` and its magnetometer the turned field plus a hard iron.
    ``field_drift_ut``: a field that changes along the path (a magnet nearby)."""
    g = np.random.default_rng(seed)
    n_sub = 10  # exact-enough orientation: ten sub-steps per sample
    t_fine = np.arange(0.0, duration, 1.0 / (RATE * n_sub))
    moving = np.clip((t_fine - STILL_S) / 2.0, 0.0, 1.0)  # eases in over 2 s
    w = np.zeros((len(t_fine), 3))
    for ax in range(3):
        for f, ph in zip(g.uniform(0.1, 0.8, 3), g.uniform(0, 2 * np.pi, 3), strict=True):
            w[:, ax] += amplitude / 3 * np.sin(2 * np.pi * f * t_fine + ph)
    w *= moving[:, None]
    steps = Rotation.from_rotvec(w[:-1] / (RATE * n_sub))
    rots = [Rotation.identity()]
    for s in steps:
        rots.append(rots[-1] * s)  # body-frame rate: R ← R exp(ω dt)
    r = Rotation.concatenate(rots)[::n_sub]
    t, w = t_fine[::n_sub], w[::n_sub]
    b_world = np.broadcast_to(B_ENU, (len(t), 3)).copy()
    if field_drift_ut:
        # the vertical field grows as the sensor's x axis points east: where the arm
        # reaches, as towards a magnet (a change turning with the sensor would be hard iron)
        east = r.apply(np.array([1.0, 0.0, 0.0]))[:, :1]
        b_world += field_drift_ut * east * np.array([0.0, 0.0, 1.0])
    hard_iron = np.array([4.0, -3.0, 2.5])
    mag = r.inv().apply(b_world) + hard_iron + g.normal(0, 0.3, (len(t), 3))
    bias = np.radians([1.5, -2.0, 0.8])
    gyr = w @ t_gyro.T + bias + g.normal(0, 0.003, (len(t), 3))
    acc = r.inv().apply(np.array([0.0, 0.0, 9.81])) + g.normal(0, 0.02, (len(t), 3))
    return SensorStream(t, acc, gyr, mag)


def _bias(s: SensorStream) -> np.ndarray:
    return np.asarray(s.gyr[s.t < STILL_S].mean(axis=0))


def test_the_matrix_and_hard_iron_come_back_from_turns_in_a_uniform_field() -> None:
    s = _stream()
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    assert fit.applied, fit.reason
    assert np.abs(fit.matrix - np.linalg.inv(T_GYRO)).max() < 0.004  # 0.4 % of 2.5 %
    assert np.abs(fit.hard_iron_ut - [4.0, -3.0, 2.5]).max() < 0.5
    assert fit.chi2 > 100 and fit.windows >= 600
    # Its standard errors describe its errors (the jackknife is not blind to them).
    err = np.abs(fit.matrix - np.linalg.inv(T_GYRO))
    assert np.all(err < 4 * np.hypot(fit.std, MODEL_ERROR))


def test_a_gyro_without_scale_errors_is_left_alone() -> None:
    s = _stream(t_gyro=np.eye(3))
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    assert not fit.applied and "no significant" in fit.reason, fit.reason
    assert np.abs(fit.matrix - np.eye(3)).max() < 0.004


def test_a_field_that_changes_along_the_path_is_refused() -> None:
    s = _stream(field_drift_ut=3.0)
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    assert not fit.applied and "not uniform" in fit.reason, fit.reason


def test_too_little_rotation_is_refused_with_the_reason() -> None:
    s = _stream(amplitude=0.1)
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    assert not fit.applied and "too little rotation" in fit.reason, fit.reason


def test_gaps_and_bad_samples_are_left_out_of_the_windows() -> None:
    s = _stream()
    whole = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    keep = (s.t < 30.0) | (s.t > 31.5)  # a 1.5 s outage
    mag = s.mag[keep].copy()
    mag[4000] = np.nan  # one bad sample
    gappy = SensorStream(s.t[keep], s.acc[keep], s.gyr[keep], mag)
    fit = fit_gyro_matrix(gappy, _bias(s), STILL_S, STILL_S)
    assert fit.applied and 0 < whole.windows - fit.windows <= 17, (whole.windows, fit.windows)
    assert np.abs(fit.matrix - np.linalg.inv(T_GYRO)).max() < 0.004
    assert np.all(np.isfinite(fit.matrix))


def test_an_implausible_correction_is_refused() -> None:
    s = _stream()
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S, GyroScaleLimits(max_deviation=0.01))
    assert not fit.applied and "implausible" in fit.reason, fit.reason


def _calibration() -> BodyCalibration:
    return BodyCalibration(
        q_enu_gb=np.array([1.0, 0, 0, 0]),
        upper_sensor_to_segment=np.array([1.0, 0, 0, 0]),
        lower_sensor_to_segment=np.array([1.0, 0, 0, 0]),
        upper_length_m=0.3,
        lower_length_m=0.25,
    )


def test_sensors_with_a_matrix_or_an_imu_calibration_are_not_fitted() -> None:
    s = _stream()
    streams = {"upper": s, "lower": s}
    still = dataclasses.replace(
        _calibration(), gyro_bias_upper_rad_s=_bias(s), gyro_bias_lower_rad_s=_bias(s)
    )
    given = dataclasses.replace(still, gyro_matrix_upper=np.eye(3))
    cal, report = self_calibrate_gyros(given, streams, STILL_S, imu_calibrated={"lower"})
    assert cal is given and not report.applied
    assert set(report.fits) == {"lower"} and "IMU calibration" in report.fits["lower"].reason
    cal, report = self_calibrate_gyros(still, streams, STILL_S)
    assert report.applied and cal.gyro_matrix_upper is not None
    assert np.abs(cal.gyro_matrix("lower") - np.linalg.inv(T_GYRO)).max() < 0.004


def test_the_matrices_survive_the_json_round_trip() -> None:
    m = np.linalg.inv(T_GYRO)
    cal = dataclasses.replace(_calibration(), gyro_matrix_lower=m)
    back = BodyCalibration.from_json(json.loads(json.dumps(cal.to_json())))
    assert back.gyro_matrix_upper is None and np.array_equal(back.gyro_matrix("lower"), m)
    with pytest.raises(ValueError, match="gyro_matrix_upper"):
        BodyCalibration.from_json({**cal.to_json(), "gyro_matrix_upper": [[1, 0], [0, 1]]})


def _session(effects: tuple[str, ...], seed: int) -> tuple[SimConfig, object]:
    cfg = SimConfig(
        movement=MovementSpec(kind="swing", free_after=True), seed=seed,
        duration_s=10.0 + 7.0 + 5.0 + 60.0, realism=Realism(effects),
    )  # fmt: skip
    return cfg, simulate(cfg)


def _wrist_cm(cfg: SimConfig, res: object, tc: TrackerConfig) -> float:
    out = process_session(res.streams, tc)  # type: ignore[attr-defined]
    truth = res.truth.at(out.t)  # type: ignore[attr-defined]
    sel = truth.phase == "moving"
    return float(np.linalg.norm(out.wrist - truth.wrist, axis=1)[sel].mean() * 100)


def test_the_ekf_with_the_matrix_tracks_a_scaled_gyro_as_the_true_one() -> None:
    cfg, res = _session((), 4)
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    tc = tracking_setup(res.streams, TrackerConfig(**lengths, side=cfg.side)).config
    t = np.array([[1.03, 0.02, 0.0], [0.0, 0.97, -0.01], [0.01, 0.0, 1.0]])
    scaled = {n: SensorStream(s.t, s.acc, s.gyr @ t.T, s.mag) for n, s in res.streams.items()}
    fixed = dataclasses.replace(
        tc.calibration,
        gyro_matrix_upper=np.linalg.inv(t), gyro_matrix_lower=np.linalg.inv(t),
        gyro_bias_upper_rad_s=t @ tc.calibration.gyro_bias_upper_rad_s,
        gyro_bias_lower_rad_s=t @ tc.calibration.gyro_bias_lower_rad_s,
    )  # fmt: skip
    a = process_session(res.streams, tc)
    b = process_session(scaled, dataclasses.replace(tc, calibration=fixed))
    c = process_session(scaled, tc)
    assert np.abs(a.wrist - b.wrist).max() < 1e-6
    assert np.abs(a.wrist - c.wrist).max() > 0.005  # the scale error matters without it


@pytest.mark.parametrize("seed", [101, 102, 103])
def test_realistic_datasheet_errors_track_better_with_the_self_calibration(seed: int) -> None:
    cfg, res = _session(("imu",), seed)
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    base = TrackerConfig(**lengths, side=cfg.side)
    setup = tracking_setup(res.streams, base)  # type: ignore[attr-defined]
    assert setup.gyro is not None and all(f.applied for f in setup.gyro.fits.values())
    without = dataclasses.replace(
        setup.config,
        calibration=dataclasses.replace(
            setup.config.calibration, gyro_matrix_upper=None, gyro_matrix_lower=None
        ),
    )
    raw, fixed = _wrist_cm(cfg, res, without), _wrist_cm(cfg, res, setup.config)
    # 2.7–6.1 cm without: the gyro part of the error goes, the accelerometer's stays.
    assert fixed < 0.9 * raw and fixed < 2.6, (raw, fixed)


def test_sensors_without_scale_errors_keep_the_identity() -> None:
    cfg, res = _session(("skin", "tissue"), 103)
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    setup = tracking_setup(res.streams, TrackerConfig(**lengths, side=cfg.side))  # type: ignore[attr-defined]
    assert setup.gyro is not None and not setup.gyro.applied
    assert setup.config.calibration.gyro_matrix_upper is None


def test_a_hard_iron_is_not_taken_for_a_scale_error_on_an_elbow_and_pronation_movement() -> None:
    # Rotation mostly about two axes couples the hard iron and the scale: fitting them by
    # turns had stopped 1 % low on every axis here and applied it (wrist 0.27 -> 0.92 cm).
    res = simulate(SimConfig(movement=MovementSpec(kind="flexpron"), duration_s=70.0, seed=2))
    s = res.streams["lower"]
    fit = fit_gyro_matrix(s, _bias(s), float(s.t[0]) + STILL_S, STILL_S)
    assert np.abs(fit.matrix - np.eye(3)).max() < 0.003, fit.matrix
    assert not fit.applied, fit.chi2


def test_a_fit_that_does_not_converge_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    import threedarm_gui.core.gyro_self_calibration as gsc

    monkeypatch.setattr(gsc, "_solve", lambda *a, **k: (np.full((3, 3), np.nan), np.zeros(3)))
    s = _stream()
    fit = fit_gyro_matrix(s, _bias(s), STILL_S, STILL_S)
    assert not fit.applied and "did not converge" in fit.reason
    assert np.array_equal(fit.matrix, np.eye(3))
