"""The gyro's scale and cross-axis errors found against gravity (``core.gyro_gravity_fit``)
for a sensor on a segment that turns about a fixed point, where the field is not uniform:
on a rigid segment turned about a pivot made here (exact kinematics with scipy, positions
differentiated on a fine grid, not the fit's model), on the realistic simulator with a
magnet near the workspace, and the checks that keep it off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.gyro_self_calibration import fit_gyro_matrix
from threedarm_gui.core.joint_angles import joint_angles
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SensorModel, SimConfig, simulate
from threedarm_gui.sim.isb_truth import isb_truth

RATE = 100.0
STILL_S = 10.0
T_GYRO = np.array([[1.025, 0.012, -0.008], [-0.015, 0.975, 0.018], [0.006, -0.011, 1.02]])
#: The sensor in the segment's axes from the pivot (m): 28 cm below it, 3 cm off the axis.
SENSOR_FROM_PIVOT = np.array([0.03, 0.0, -0.28])
ACC_OFFSET = np.array([0.2, -0.3, 0.15])  # m/s², an uncorrected accelerometer's


def _pivot_stream(*, pivot_accel_m_s2: float = 0.0, seed: int = 5) -> SensorStream:
    """STILL_S s hanging still, then 70 s of smooth random turns about the pivot; the field
    grows towards where the segment reaches (not uniform). ``pivot_accel_m_s2``: the pivot
    sways (1.5 Hz, world x) once the turns start — a shoulder that does not stay put."""
    g = np.random.default_rng(seed)
    n_sub = 10
    dt = 1.0 / (RATE * n_sub)
    t_fine = np.arange(0.0, STILL_S + 70.0, dt)
    moving = np.clip((t_fine - STILL_S) / 2.0, 0.0, 1.0)
    w = np.zeros((len(t_fine), 3))
    for ax in range(3):
        for f, ph in zip(g.uniform(0.1, 0.6, 3), g.uniform(0, 2 * np.pi, 3), strict=True):
            w[:, ax] += 0.8 * np.sin(2 * np.pi * f * t_fine + ph)
    w *= moving[:, None]
    rots = [Rotation.identity()]
    for s in Rotation.from_rotvec(w[:-1] * dt):
        rots.append(rots[-1] * s)  # body-frame rate
    r = Rotation.concatenate(rots)
    pos = r.apply(SENSOR_FROM_PIVOT)
    sway = -np.sin(2 * np.pi * 1.5 * t_fine) * moving  # from the end of the still pose on
    pos[:, 0] += pivot_accel_m_s2 / (2 * np.pi * 1.5) ** 2 * sway
    acc_world = np.gradient(np.gradient(pos, dt, axis=0), dt, axis=0)
    keep = slice(n_sub, -n_sub, n_sub)  # away from the differences' ends
    t, r, w = t_fine[keep], r[keep], w[keep]
    f = r.inv().apply(acc_world[keep] + np.array([0.0, 0.0, 9.81]))
    east = r.apply(np.array([1.0, 0.0, 0.0]))[:, :1]
    b_world = np.array([0.0, 20.0, -43.0]) + 8.0 * east * np.array([0.0, 0.0, 1.0])
    mag = r.inv().apply(b_world) + g.normal(0, 0.3, (len(t), 3))
    bias = np.radians([1.5, -2.0, 0.8])
    gyr = w @ T_GYRO.T + bias + g.normal(0, 0.003, (len(t), 3))
    acc = f + ACC_OFFSET + g.normal(0, 0.03, (len(t), 3))
    return SensorStream(t - t[0], acc, gyr, mag)


def _fit(s: SensorStream, about_fixed_point: bool = True):  # type: ignore[no-untyped-def]
    bias = np.asarray(s.gyr[s.t < STILL_S].mean(axis=0))
    return fit_gyro_matrix(s, bias, STILL_S, STILL_S, about_fixed_point=about_fixed_point)


def test_the_matrix_and_the_pivot_come_back_against_gravity_where_the_field_is_not_uniform() -> (
    None
):
    s = _pivot_stream()
    fit = _fit(s)
    assert fit.field_reason.startswith("field not uniform"), fit.field_reason
    assert fit.reference == "gravity" and fit.applied, fit.reason
    assert np.abs(fit.matrix - np.linalg.inv(T_GYRO)).max() < 0.003, fit.matrix
    assert fit.point_m is not None
    assert np.linalg.norm(fit.point_m + SENSOR_FROM_PIVOT) < 0.01, fit.point_m
    js = fit.to_json()
    assert js["reference"] == "gravity" and len(js["point_m"]) == 3 and js["field_reason"]
    # Off, the field's refusal stands and the gyro keeps its errors.
    off = _fit(s, about_fixed_point=False)
    assert not off.applied and off.reference == "field"


def test_a_shoulder_that_does_not_stay_put_is_refused_with_the_reason() -> None:
    fit = _fit(_pivot_stream(pivot_accel_m_s2=1.0))
    assert fit.reference == "gravity" and not fit.applied
    assert fit.reason.startswith("the shoulder did not stay put"), fit.reason


def test_a_sensor_without_scale_errors_is_left_alone_against_gravity() -> None:
    s = _pivot_stream()
    bias = np.radians([1.5, -2.0, 0.8])
    plain = SensorStream(s.t, s.acc, (s.gyr - bias) @ np.linalg.inv(T_GYRO).T + bias, s.mag)
    fit = _fit(plain)
    assert fit.reference == "gravity" and not fit.applied
    assert fit.reason.startswith("no significant scale error"), fit.reason


def _plane_rms(seed: int, gravity: bool, monkeypatch: pytest.MonkeyPatch) -> float:
    import threedarm_gui.core.gyro_self_calibration as gsc

    if not gravity:
        monkeypatch.setattr(gsc, "_fit_against_gravity", lambda *a: a[4])
    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=70.0, seed=seed,
        sensors=SensorModel(), realism=Realism(("imu", "dipole")),
    )  # fmt: skip
    sim = simulate(cfg)
    assert sim.truth is not None
    streams, _ = accel_corrected_streams(sim.streams, set())
    setup = tracking_setup(streams, TrackerConfig(side=cfg.side))
    assert setup.gyro is not None
    upper = setup.gyro.fits["upper"]
    assert upper.reference == ("gravity" if gravity else "field")
    assert upper.applied == gravity, upper.reason
    res = process_session(streams, dataclasses.replace(setup.config))
    est = joint_angles(res.q_upper, res.q_lower, cfg.side).as_dict()
    ref = isb_truth(sim.truth.at(res.t), cfg.side, lock_deg=20.0)
    ok = (res.t > STILL_S) & np.isfinite(ref.shoulder_plane)
    err = (est["shoulder_plane"][ok] - ref.shoulder_plane[ok] + 180.0) % 360.0 - 180.0
    return float(np.sqrt(np.mean(err**2)))


def test_a_magnet_near_the_workspace_no_longer_costs_the_plane_of_elevation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Datasheet gyro errors and a dipole: the field fit refuses the upper arm's gyro, whose
    # 3 % scale errors then turn the plane of elevation by degrees.
    with_gravity = _plane_rms(109, True, monkeypatch)
    without = _plane_rms(109, False, monkeypatch)
    assert with_gravity < 3.0 and without > 3.0 * with_gravity, (with_gravity, without)
