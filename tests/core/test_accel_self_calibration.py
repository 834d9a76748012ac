"""The accelerometer self-calibration (``core.accel_self_calibration``): both sensors'
offsets and scale/cross-axis matrices found from the arm's own motion, on the realistic
simulator (whose accelerometer is the differentiated position of the sensor point, written
without the fit's joint model); the checks that keep it off; and the tracking it helps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from threedarm_gui.core.accel_self_calibration import (
    AccelFit,
    AccelScaleLimits,
    AccelSelfCalibrator,
    accel_corrected_calibration,
    accel_corrected_streams,
    fit_accelerometers,
)
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.sim.simulate import ArmSimulator


def _config(effects: tuple[str, ...], seed: int, **kw: object) -> SimConfig:
    """The benchmark's realistic session: still pose, swing, rest, a minute of free motion."""
    return SimConfig(
        movement=MovementSpec(kind="swing", free_after=True),
        seed=seed,
        duration_s=82.0,
        realism=Realism(effects),
        **kw,  # type: ignore[arg-type]
    )


def _truth(cfg: SimConfig) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per sensor the true correction: ``A = T⁻¹`` and the offset ``b``."""
    sim = ArmSimulator(cfg)
    return {
        ch.name: (np.linalg.inv(sim.placements[ch.name].accel_t), ch.constants.accel_bias)
        for ch in sim.channels
    }


@pytest.mark.parametrize("seed", [21, 22])
def test_datasheet_errors_are_found_from_the_arm_motion(seed: int) -> None:
    cfg = _config(("imu",), seed)
    report = fit_accelerometers(simulate(cfg).streams)
    assert report.with_field, report.to_json()
    for name, (a_true, b_true) in _truth(cfg).items():
        fit = report.fits[name]
        assert fit.applied, (name, fit.reason)
        # Offsets up to 0.6 m/s² and matrices 1.5–3 % from the identity, found to a few %.
        assert np.abs(fit.bias_m_s2 - b_true).max() < 0.03, (name, fit.bias_m_s2, b_true)
        assert np.abs(fit.matrix - a_true).max() < 0.01, name
        # Their standard errors cover the truth.
        z = (fit.bias_m_s2 - b_true) / np.hypot(fit.bias_std_m_s2, 0.01)
        assert np.abs(z).max() < 5.0, (name, z)


def test_a_field_bent_by_a_magnet_is_not_used_and_the_offsets_are_still_found() -> None:
    cfg = _config(("imu", "dipole"), 23)
    report = fit_accelerometers(simulate(cfg).streams)
    assert not report.with_field
    assert report.field_spread_ut > 1.5 * report.still_noise_ut
    for name, (_, b_true) in _truth(cfg).items():
        fit = report.fits[name]
        assert fit.applied, (name, fit.reason)
        assert np.abs(fit.bias_m_s2 - b_true).max() < 0.05, name
        # Without the field a turn of the axes is not observable: a symmetric matrix.
        assert np.allclose(fit.matrix, fit.matrix.T)


def test_accelerometers_without_errors_are_left_alone() -> None:
    exact = dataclasses.replace(SensorModel(), accel_bias_ms2=0.0)
    report = fit_accelerometers(simulate(_config((), 24, sensors=exact)).streams)
    for name, fit in report.fits.items():
        assert not fit.applied, name
        assert fit.reason.startswith("no significant error"), fit.reason
        assert np.abs(fit.bias_m_s2).max() < 0.02


def test_the_checks_refuse_with_their_reasons() -> None:
    streams = simulate(_config(("imu",), 21)).streams
    tight = fit_accelerometers(streams, limits=AccelScaleLimits(max_bias_m_s2=0.05))
    assert all(f.reason.startswith("implausible correction") for f in tight.fits.values())
    report = fit_accelerometers(streams, imu_calibrated={"upper"})
    assert not report.fits["upper"].applied and "IMU calibration" in report.fits["upper"].reason
    assert report.fits["lower"].applied
    out, _ = accel_corrected_streams(streams, imu_calibrated={"upper"})
    assert out["upper"] is streams["upper"]
    assert not np.array_equal(out["lower"].acc, streams["lower"].acc)


def test_a_still_recording_has_too_little_motion() -> None:
    still = SimConfig(movement=MovementSpec(kind="still"), duration_s=30.0)
    report = fit_accelerometers(simulate(still).streams)
    assert not report.fits and report.reason.startswith("too little arm motion")
    assert report.to_json()["reason"] == report.reason
    assert not report.applied


def test_corrected_streams_track_the_arm_as_well_as_exact_sensors() -> None:
    """The corrected readings: the tracker's wrist error comes down to what the same
    session with the true correction gives (within 30 %)."""
    from threedarm_gui.core.pipeline import TrackerConfig, process_session
    from threedarm_gui.core.samples import SensorStream
    from threedarm_gui.core.tracking_setup import tracking_setup

    cfg = _config(("imu",), 22)
    res = simulate(cfg)
    assert res.truth is not None
    truth = _truth(cfg)
    exact = {
        n: SensorStream(s.t, (s.acc - truth[n][1]) @ truth[n][0].T, s.gyr, s.mag)
        for n, s in res.streams.items()
    }
    own, _ = accel_corrected_streams(res.streams)

    def wrist_cm(streams: dict[str, SensorStream]) -> float:
        tc = TrackerConfig(upper_length_m=cfg.upper_length_m, lower_length_m=cfg.lower_length_m)
        out = process_session(streams, tracking_setup(streams, tc).config)
        sel = out.t > out.t[0] + 22.0
        w = res.truth.at(out.t).wrist  # type: ignore[union-attr]
        return float(np.mean(np.linalg.norm(out.wrist - w, axis=1)[sel]) * 100)

    raw, fitted, ideal = wrist_cm(res.streams), wrist_cm(own), wrist_cm(exact)
    assert fitted < 1.3 * ideal + 0.05 and raw > 2 * fitted, (raw, fitted, ideal)


@pytest.mark.parametrize("with_field", [True, False])
def test_the_analytic_jacobian_is_the_residuals_derivative(with_field: bool) -> None:
    from threedarm_gui.core import accel_self_calibration as acs

    d = acs._prepare(simulate(_config(("imu",), 21)).streams)
    assert not isinstance(d, str)
    model = acs._Model(d, with_field)
    rng = np.random.default_rng(0)
    x = np.zeros(acs._N)
    x[acs._EU], x[acs._EL] = rng.normal(0, 0.02, 9), rng.normal(0, 0.02, 9)
    x[acs._BU], x[acs._BL] = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 3)
    x[acs._OS], x[acs._OE], x[acs._OL] = rng.normal(0, 0.1, (3, 3))
    x[acs._HU], x[acs._HL] = rng.normal(0, 10, (2, 3))
    x[acs._FU] = x[acs._FL] = 50.0
    x[acs._K] = -8.0
    j = model.jacobian(x)
    num = np.empty_like(j)
    for k in range(acs._N):
        step = np.zeros(acs._N)
        step[k] = 1e-6
        num[:, k] = (model.residuals(x + step) - model.residuals(x - step)) / 2e-6
    assert j.shape == num.shape
    assert np.abs(j - num).max() < 1e-5 * max(1.0, np.abs(num).max())


def test_a_shoulder_that_moves_is_refused_as_not_fitting_the_model() -> None:
    moving = SimConfig(movement=MovementSpec(kind="free"), duration_s=70.0, shoulder_rms_m=0.02)
    report = fit_accelerometers(simulate(moving).streams)
    assert report.residual_rms_m_s2 > AccelScaleLimits().max_residual_m_s2
    for fit in report.fits.values():
        assert not fit.applied and fit.reason.startswith("the motion does not fit"), fit.reason
    fixed = fit_accelerometers(simulate(dataclasses.replace(moving, shoulder_rms_m=0.0)).streams)
    assert fixed.residual_rms_m_s2 < AccelScaleLimits().max_residual_m_s2 / 3


def _true_fits(cfg: SimConfig) -> dict[str, AccelFit]:
    return {n: AccelFit(matrix=a, bias_m_s2=b, applied=True) for n, (a, b) in _truth(cfg).items()}


def test_the_calibration_turned_to_corrected_readings_matches_calibrating_from_them() -> None:
    """Live, the correction arrives after the still pose: the still-pose calibration is
    turned to the corrected readings. That must be what calibrating from corrected readings
    gives (a file's tracking does so)."""
    from threedarm_gui.core import quaternion as qt
    from threedarm_gui.core.still_pose import align_from_still_pose

    cfg = _config(("imu",), 22)
    streams = simulate(cfg).streams
    fits = _true_fits(cfg)
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    raw = align_from_still_pose(streams, **lengths)
    turned = accel_corrected_calibration(raw, fits)
    direct = align_from_still_pose({n: fits[n].apply(s) for n, s in streams.items()}, **lengths)
    for name in ("upper", "lower"):
        key = f"{name}_sensor_to_segment"
        moved = np.degrees(qt.angle_between(getattr(raw, key), getattr(turned, key)))
        off = np.degrees(qt.angle_between(getattr(direct, key), getattr(turned, key)))
        assert moved > 1.0 and off < 0.05 * moved + 0.05, (name, moved, off)
        dip = getattr(turned, f"mag_dip_{name}_rad") - getattr(direct, f"mag_dip_{name}_rad")
        assert abs(np.degrees(dip)) < 0.05
        assert np.allclose(turned.accel_bias(name), fits[name].bias_m_s2)
        assert turned.accel_corrected(name)
    gb = np.degrees(qt.angle_between(direct.q_enu_gb, turned.q_enu_gb))
    gb_moved = np.degrees(qt.angle_between(direct.q_enu_gb, raw.q_enu_gb))
    assert gb < 0.05 * gb_moved + 0.05, (gb, gb_moved)
    offset = np.degrees(direct.lower_heading_offset_rad - turned.lower_heading_offset_rad)
    assert abs(offset) < 0.1, offset
    # Applied once: a second call changes nothing.
    assert accel_corrected_calibration(turned, fits) is turned


def test_the_tracker_applies_a_calibrations_accelerometer_correction() -> None:
    """Raw readings with the turned calibration track as corrected readings with their own
    still-pose calibration (and far better than raw readings with the raw one)."""
    from threedarm_gui.core.pipeline import TrackerConfig, process_session
    from threedarm_gui.core.still_pose import align_from_still_pose

    cfg = _config(("imu",), 22)
    res = simulate(cfg)
    assert res.truth is not None
    fits = _true_fits(cfg)
    lengths = {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}
    corrected = {n: fits[n].apply(s) for n, s in res.streams.items()}

    def wrist_cm(streams: dict, calibration: object) -> float:
        tc = TrackerConfig(**lengths, calibration=calibration)  # type: ignore[arg-type]
        out = process_session(streams, tc)
        sel = out.t > out.t[0] + 22.0
        w = res.truth.at(out.t).wrist  # type: ignore[union-attr]
        return float(np.mean(np.linalg.norm(out.wrist - w, axis=1)[sel]) * 100)

    # The gyros' true corrections on all sides: the comparison is about the accelerometers.
    sim = ArmSimulator(cfg)
    gyro = {f"gyro_matrix_{n}": np.linalg.inv(sim.placements[n].gyro_t) for n in fits}

    def aligned(streams: dict) -> object:
        return dataclasses.replace(align_from_still_pose(streams, **lengths), **gyro)

    raw_cal = aligned(res.streams)
    own = wrist_cm(corrected, aligned(corrected))
    turned = wrist_cm(res.streams, accel_corrected_calibration(raw_cal, fits))  # type: ignore[arg-type]
    raw = wrist_cm(res.streams, raw_cal)
    assert abs(turned - own) < 0.1 * own + 0.03 and raw > 2 * turned, (raw, turned, own)


def test_the_corrections_survive_the_calibration_json() -> None:
    from threedarm_gui.core.body_calibration import BodyCalibration
    from threedarm_gui.core.still_pose import align_from_still_pose

    cfg = _config(("imu",), 21)
    raw = align_from_still_pose(simulate(cfg).streams, upper_length_m=0.3, lower_length_m=0.25)
    turned = accel_corrected_calibration(raw, _true_fits(cfg))
    back = BodyCalibration.from_json(turned.to_json())
    for name in ("upper", "lower"):
        assert np.allclose(back.accel_matrix(name), turned.accel_matrix(name))
        assert np.allclose(back.accel_bias(name), turned.accel_bias(name))
    assert not BodyCalibration.from_json(raw.to_json()).accel_corrected("upper")
    with pytest.raises(ValueError, match="accel_bias_upper_m_s2"):
        BodyCalibration.from_json({**turned.to_json(), "accel_bias_upper_m_s2": [0.1, 0.2]})


def test_the_live_calibrator_fits_what_the_file_fit_finds() -> None:
    from tests.live_samples import live_samples
    from threedarm_gui.core.still_pose import align_from_still_pose

    cfg = _config(("imu",), 21)
    streams = simulate(cfg).streams
    cal = align_from_still_pose(streams, upper_length_m=0.3, lower_length_m=0.25)
    live = AccelSelfCalibrator(cal, preroll_s=2.0)
    t_cal = 10.0  # the calibration reaches the app at the still pose's end
    samples = [s for s in live_samples(streams) if s.t >= t_cal - 2.0]
    done_at = None
    for s in samples:
        live.push(s)
        if live.done:
            done_at = s.t
            break
    assert done_at is not None and done_at - t_cal < 63.0, done_at  # the first attempt
    truth = _truth(cfg)
    assert set(live.fits) == {"upper", "lower"}
    for name, fit in live.fits.items():
        assert np.abs(fit.bias_m_s2 - truth[name][1]).max() < 0.05, name
    # Sensors already corrected (or by an IMU calibration) are not fitted.
    assert AccelSelfCalibrator(accel_corrected_calibration(cal, live.fits)).done
    assert AccelSelfCalibrator(cal, imu_calibrated={"upper", "lower"}).done


def test_bad_samples_are_left_out_of_the_fit() -> None:
    """A NaN, an all-zero field and a saturated accelerometer sample change nothing."""
    cfg = _config(("imu",), 21)
    streams = simulate(cfg).streams
    clean = fit_accelerometers(streams)
    s = streams["lower"]
    acc, mag = s.acc.copy(), s.mag.copy()
    acc[3000, 1] = np.nan
    mag[4000] = 0.0
    acc[5000, 0] = 400.0
    dirty = dict(streams, lower=dataclasses.replace(s, acc=acc, mag=mag))
    report = fit_accelerometers(dirty)
    for name in ("upper", "lower"):
        assert report.fits[name].applied, report.fits[name].reason
        assert np.isfinite(report.fits[name].bias_m_s2).all()
        diff = report.fits[name].bias_m_s2 - clean.fits[name].bias_m_s2
        assert np.abs(diff).max() < 0.01, name
