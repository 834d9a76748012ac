"""Heading refinement from the elbow axis: the joint-axis fit on analytic data, the
refinement on simulated sessions (swing plane turned, flexion with pronation), its refusals,
the live refiner, and the reason given for swings too slow or too small to detect."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.swing_calibration import (
    CalibrationError,
    ElbowAxisRefiner,
    calibrate_swing,
    fit_elbow_axes,
    refine_with_elbow_axis,
    turn_heading,
)
from threedarm_gui.core.swing_calibration.joint_axis import (
    fit_elbow_axes_and_biases,
    relative_orientation,
)
from threedarm_gui.sim import (
    Mounting,
    MovementSpec,
    SimConfig,
    SwingParams,
    merge_samples,
    simulate,
)

H = 1e-4


def _rates(rot: object, t: np.ndarray) -> np.ndarray:
    """Body rates (N, 3) of a Rotation-valued function of time by central differences."""
    r_p, r_m = rot(t + H), rot(t - H)  # type: ignore[operator]
    out: np.ndarray = (r_m.inv() * r_p).as_rotvec() / (2 * H)
    return out


def _arm(pronation: bool, seed: int) -> tuple[np.ndarray, np.ndarray, Rotation, Rotation, float]:
    """Analytic 2-DoF elbow on a moving upper arm with random sensor mountings.

    Returns upper and lower sensor rates (N, 3), the two mountings (segment←sensor) and dt.
    """
    rng = np.random.default_rng(seed)
    m_u = Rotation.random(random_state=seed)
    m_l = Rotation.random(random_state=seed + 100)
    dt = 0.01
    t = np.arange(0.0, 20.0, dt)
    f1, f2, f3 = rng.uniform(0.2, 0.5, 3)

    def upper(tt: np.ndarray) -> Rotation:
        rv = 0.4 * np.stack([np.sin(f1 * tt), np.sin(1.3 * f2 * tt), 0.5 * np.sin(f3 * tt)], 1)
        return Rotation.from_rotvec(rv)

    def lower_rel(tt: np.ndarray) -> Rotation:
        flex = 1.0 - np.cos(2 * np.pi * 0.3 * tt)
        pron = 1.0 * np.sin(2 * np.pi * 0.23 * tt) if pronation else 0.0 * tt
        return Rotation.from_rotvec(flex[:, None] * [0.0, 1.0, 0.0]) * Rotation.from_rotvec(
            pron[:, None] * [0.0, 0.0, 1.0]
        )

    w_u = _rates(lambda tt: upper(tt) * m_u, t)
    w_l = _rates(lambda tt: upper(tt) * lower_rel(tt) * m_l, t)
    noise = np.random.default_rng(seed + 1)
    w_u += 0.003 * noise.normal(size=w_u.shape)
    w_l += 0.003 * noise.normal(size=w_l.shape)
    return w_u, w_l, m_u, m_l, dt


@pytest.mark.parametrize("pronation", [False, True])
def test_joint_axis_fit_recovers_the_flexion_axis(pronation: bool) -> None:
    w_u, w_l, m_u, m_l, dt = _arm(pronation, seed=3)
    q_ul0 = (m_u.inv() * m_l).as_quat(scalar_first=True)  # straight elbow at t = 0
    q_ul = relative_orientation(w_u, w_l, dt, q_ul0)
    j1_true = m_u.inv().apply([0.0, 1.0, 0.0])
    j2_true = m_l.inv().apply([0.0, 0.0, 1.0])
    # Start 12° off about the upper arm's long axis (what a turned swing plane does).
    turn = Rotation.from_rotvec(np.radians(12.0) * m_u.inv().apply([0.0, 0.0, 1.0]))
    fit = fit_elbow_axes(w_u, w_l, q_ul, dt, turn.apply(j1_true), j2_true)
    err = np.degrees(np.arccos(min(1.0, abs(float(fit.j1_upper @ j1_true)))))
    assert err < 0.5, err
    assert fit.relative_residual < 0.1
    assert fit.flexion_range_deg == pytest.approx(np.degrees(2.0), abs=3.0)
    if pronation:
        assert fit.pronation_range_deg > 90.0
        assert np.degrees(np.arccos(min(1.0, float(fit.j2_lower @ j2_true)))) < 2.0


@pytest.mark.parametrize("pronation", [False, True])
def test_joint_axis_fit_finds_the_gyro_biases_the_rest_left(pronation: bool) -> None:
    """Rates still biased by 0.2-0.3 deg/s (what a rest that is not quite still leaves):
    integrated, the relative orientation drifts by several degrees over 20 s and the
    plain fit's flexion axis with it; the joint fit finds the biases and the axis."""
    w_u, w_l, m_u, m_l, dt = _arm(pronation, seed=5)
    b_u, b_l = np.radians([0.2, -0.1, 0.15]), np.radians([-0.1, 0.25, 0.1])
    w_u, w_l = w_u + b_u, w_l + b_l
    q_ul0 = (m_u.inv() * m_l).as_quat(scalar_first=True)
    j1_true = m_u.inv().apply([0.0, 1.0, 0.0])
    j2_true = m_l.inv().apply([0.0, 0.0, 1.0])
    turn = Rotation.from_rotvec(np.radians(8.0) * m_u.inv().apply([0.0, 0.0, 1.0]))

    def err(j1: np.ndarray) -> float:
        return float(np.degrees(np.arccos(min(1.0, abs(float(j1 @ j1_true))))))

    plain = fit_elbow_axes(
        w_u, w_l, relative_orientation(w_u, w_l, dt, q_ul0), dt, turn.apply(j1_true), j2_true
    )
    joint = fit_elbow_axes_and_biases(w_u, w_l, dt, q_ul0, 0, turn.apply(j1_true), j2_true)
    assert err(plain.j1_upper) > 1.0  # the drift the joint fit is for
    assert err(joint.fit.j1_upper) < 0.15, err(joint.fit.j1_upper)
    # The relative orientation, which is what the biases are for, is found again (the
    # biases themselves only so far as they change it: a part both sensors share is not).
    q_true = relative_orientation(w_u - b_u, w_l - b_l, dt, q_ul0)
    drift = np.degrees(qt.angle_between(joint.q_ul, q_true))
    assert drift.max() < 0.6, drift.max()  # about the flexion axis it is not seen
    plain_drift = np.degrees(qt.angle_between(relative_orientation(w_u, w_l, dt, q_ul0), q_true))
    assert plain_drift.max() > 3.0, plain_drift.max()
    # Its standard error covers the error left.
    assert err(joint.fit.j1_upper) < 3 * np.degrees(np.sqrt(np.trace(joint.fit.j1_cov))) + 0.02
    assert joint.fit.relative_residual < plain.relative_residual


def test_joint_axis_fit_refuses_without_elbow_motion() -> None:
    w = np.zeros((500, 3))
    with pytest.raises(CalibrationError, match="elbow"):
        fit_elbow_axes(w, w, np.tile(qt.IDENTITY, (500, 1)), 0.01, np.eye(3)[1], np.eye(3)[2])


def _session(seed: int, tilt: float, **kw: object) -> tuple[SimConfig, object]:
    cfg = SimConfig(
        movement=MovementSpec(
            kind="swing",
            swing=SwingParams(plane_tilt_deg=tilt, **kw),  # type: ignore[arg-type]
            free_after=not kw,
        ),
        seed=seed,
        mounting=Mounting.random(1000 + seed),
        heading_deg=37.0 * seed,
        duration_s=40.0 if not kw else None,
    )
    return cfg, simulate(cfg)


def _rot_err(c: BodyCalibration, cfg: SimConfig) -> float:
    return max(
        float(np.degrees(qt.angle_between(c.upper_sensor_to_segment, cfg.mounting.upper))),
        float(np.degrees(qt.angle_between(c.lower_sensor_to_segment, cfg.mounting.lower))),
    )


@pytest.mark.parametrize(("seed", "tilt"), [(0, 9.0), (1, -7.0)])
def test_calibrate_swing_refines_a_turned_swing_plane(seed: int, tilt: float) -> None:
    cfg, sim = _session(seed, tilt)
    r = calibrate_swing(sim.streams)  # type: ignore[attr-defined]
    assert r.ok and r.calibration is not None and r.swing_calibration is not None
    assert r.elbow_axis is not None and r.elbow_axis.ok, str(r.report)
    assert r.report.by_name("elbow_axis_heading").passed
    assert _rot_err(r.swing_calibration, cfg) > abs(tilt) - 2.0  # the swing alone cannot see it
    assert _rot_err(r.calibration, cfg) < 1.5
    assert r.elbow_axis.heading_correction_deg == pytest.approx(tilt, abs=1.5)
    # Turning GB keeps the two GB headings' difference (the forearm's own north).
    assert r.calibration.lower_heading_offset_rad == r.swing_calibration.lower_heading_offset_rad
    # The library call on its own gives the same result.
    again, rep = refine_with_elbow_axis(
        r.swing_calibration,
        sim.streams,  # type: ignore[attr-defined]
        r.phases.t_rest_end,  # type: ignore[union-attr]
    )
    assert rep.ok
    assert (
        np.degrees(
            qt.angle_between(again.upper_sensor_to_segment, r.calibration.upper_sensor_to_segment)
        )
        < 0.01
    )


def test_refinement_with_flexion_and_pronation_from_a_still_start() -> None:
    """flexpron: elbow flexion with pronation after a still pose; the true calibration turned
    by 12° about the vertical is turned back."""
    cfg = SimConfig(
        movement=MovementSpec(kind="flexpron"), seed=4, mounting=Mounting.random(4), duration_s=35
    )
    sim = simulate(cfg)
    true = BodyCalibration(
        q_enu_gb=np.array(cfg.q_enu_gb),
        upper_sensor_to_segment=np.array(cfg.mounting.upper),
        lower_sensor_to_segment=np.array(cfg.mounting.lower),
        upper_length_m=cfg.upper_length_m,
        lower_length_m=cfg.lower_length_m,
        method="swing",
    )
    wrong = turn_heading(true, np.radians(12.0))
    assert _rot_err(wrong, cfg) == pytest.approx(12.0, abs=0.01)
    fixed, rep = refine_with_elbow_axis(wrong, sim.streams, t_from=0.0)
    assert rep.ok, str(rep.checks)
    assert rep.fit is not None and rep.fit.pronation_range_deg > 60.0
    assert rep.heading_correction_deg == pytest.approx(-12.0, abs=1.0)
    assert _rot_err(fixed, cfg) < 1.0
    assert np.degrees(qt.angle_between(fixed.q_enu_gb, true.q_enu_gb)) < 1.0


def _twice(streams: dict[str, SensorStream]) -> dict[str, SensorStream]:
    """The recording followed by itself: a second straight-arm swing, no elbow motion."""
    out = {}
    for name, st in streams.items():
        shift = float(st.t[-1] - st.t[0]) + float(np.median(np.diff(st.t)))
        out[name] = SensorStream(
            np.concatenate([st.t, st.t + shift]),
            np.concatenate([st.acc, st.acc]),
            np.concatenate([st.gyr, st.gyr]),
            np.concatenate([st.mag, st.mag]),
        )
    return out


def test_no_elbow_motion_keeps_the_swing_calibration_with_a_warning() -> None:
    _, sim = _session(2, 5.0, still_after_s=6.0)
    streams = _twice(sim.streams)  # type: ignore[attr-defined]
    r = calibrate_swing(streams)
    assert r.ok and r.elbow_axis is not None and not r.elbow_axis.ok
    assert r.calibration is r.swing_calibration
    warn = r.report.by_name("elbow_axis_heading")
    assert not warn.passed and warn.severity == "warning"
    assert "bend and straighten the elbow" in r.elbow_axis.reason
    off = calibrate_swing(streams, refine_heading=False)
    assert off.elbow_axis is None and off.report.ok
    # A recording that ends with the swing's rest is not refined at all (nothing to use).
    plain = calibrate_swing(sim.streams)  # type: ignore[attr-defined]
    assert plain.ok and plain.elbow_axis is None


def test_no_rest_in_the_calibration_pose_is_refused() -> None:
    _, sim = _session(0, 0.0)
    r = calibrate_swing(sim.streams)  # type: ignore[attr-defined]
    assert r.swing_calibration is not None
    tipped = dataclasses.replace(
        r.swing_calibration,
        upper_sensor_to_segment=qt.multiply(
            qt.from_axis_angle([1.0, 0.0, 0.0], np.radians(40.0)),
            r.swing_calibration.upper_sensor_to_segment,
        ),
    )
    same, rep = refine_with_elbow_axis(tipped, sim.streams, 20.0)  # type: ignore[attr-defined]
    assert not rep.ok and same is tipped
    assert rep.checks.first_failure() is not None
    assert rep.checks.first_failure().name == "elbow_anchor"  # type: ignore[union-attr]
    assert "hang still" in rep.reason


def test_live_refiner_matches_the_batch_refinement() -> None:
    cfg, sim = _session(1, -7.0)
    r = calibrate_swing(sim.streams, refine_heading=False)  # type: ignore[attr-defined]
    assert r.calibration is not None and r.phases is not None
    refiner = ElbowAxisRefiner(r.calibration, min_tracking_s=8.0, retry_every_s=3.0)
    samples = [s for s in merge_samples(sim.streams) if s.t >= r.phases.t_swing_end]  # type: ignore[attr-defined]
    states = set()
    for k in range(0, len(samples), 50):
        states.add(refiner.push_many(samples[k : k + 50]).state)
        if refiner.status.state == "refined":
            break
    assert "collecting" in states and refiner.status.state == "refined"
    assert refiner.refined is not None and refiner.calibration is refiner.refined
    assert _rot_err(refiner.calibration, cfg) < 1.5
    assert "refined" in refiner.status.message


def test_live_refiner_gives_up_without_elbow_motion() -> None:
    _, sim = _session(2, 0.0, still_after_s=14.0)
    r = calibrate_swing(sim.streams, refine_heading=False)  # type: ignore[attr-defined]
    assert r.calibration is not None and r.phases is not None
    refiner = ElbowAxisRefiner(
        r.calibration, min_tracking_s=4.0, retry_every_s=2.0, max_tracking_s=8.0
    )
    refiner.push_many([s for s in merge_samples(sim.streams) if s.t >= r.phases.t_swing_end])  # type: ignore[attr-defined]
    assert refiner.status.state == "gave_up"
    assert refiner.calibration is r.calibration
    assert "bend and straighten" in refiner.status.message


@pytest.mark.parametrize(
    ("amplitude", "duration", "words"),
    [(40.0, 10.0, "too slow to detect"), (10.0, 3.0, "too small to detect")],
)
def test_undetectable_swing_says_too_slow_or_too_small(
    amplitude: float, duration: float, words: str
) -> None:
    cfg = SimConfig(
        movement=MovementSpec(
            kind="swing", swing=SwingParams(amplitude_deg=amplitude, duration_s=duration)
        ),
        seed=1,
        mounting=Mounting.random(1),
    )
    r = calibrate_swing(simulate(cfg).streams)
    assert not r.ok and r.report.first_failure() is not None
    assert r.report.first_failure().name == "phases"  # type: ignore[union-attr]
    assert "no swing found" in r.reason and words in r.reason


def test_left_arm_heading_is_refined_too() -> None:
    cfg = SimConfig(
        movement=MovementSpec(kind="swing", swing=SwingParams(plane_tilt_deg=8.0), free_after=True),
        side="left",
        seed=0,
        mounting=Mounting.random(0),
        duration_s=40.0,
    )
    r = calibrate_swing(simulate(cfg).streams, side="left")
    assert r.ok and r.elbow_axis is not None and r.elbow_axis.ok, str(r.report)
    assert r.swing_calibration is not None and r.calibration is not None
    assert _rot_err(r.swing_calibration, cfg) > 6.0
    assert _rot_err(r.calibration, cfg) < 1.5
