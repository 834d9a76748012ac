"""Movements: shapes of the scripted tests, swing parameters, free movement ROM, C2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from threedarm_gui.core import quaternion as qt
from threedarm_gui.sim import (
    MOVEMENTS,
    ArmSimulator,
    MovementSpec,
    SensorModel,
    SimConfig,
    SwingParams,
    simulate,
)
from threedarm_gui.sim.movements import ROM_DEG


def cfg_of(kind: str, sway: float = 0.0, **kw: object) -> SimConfig:
    spec_kw = {k: kw.pop(k) for k in ("swing", "free_after", "still_s") if k in kw}
    spec = MovementSpec(kind=kind, sway_deg=sway, **spec_kw)  # type: ignore[arg-type]
    return SimConfig(movement=spec, sensors=SensorModel.ideal(), **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", MOVEMENTS)
def test_every_movement_starts_with_a_still_pose(kind: str) -> None:
    res = simulate(cfg_of(kind, sway=0.2, duration_s=30.0))
    tr = res.truth
    assert tr is not None
    still = tr.t < 9.0
    assert np.all(tr.phase[still] == "still")
    assert np.max(np.abs(tr.wrist[still] - [0.0, 0.0, -0.65])) < 0.01
    gyr = res.streams["upper"].gyr[res.streams["upper"].t < 9.0]
    assert np.max(np.linalg.norm(gyr, axis=1)) < math.radians(5.0)  # only sway
    if kind != "still":
        assert np.any(tr.phase != "still")


def test_test1_is_coronal_and_test2_sagittal_to_horizontal() -> None:
    t1 = simulate(cfg_of("test1")).truth
    t2 = simulate(cfg_of("test2")).truth
    assert t1 is not None and t2 is not None
    assert np.max(np.abs(t1.wrist[:, 0])) < 1e-9  # no forward/backward component
    assert np.max(t1.wrist[:, 1]) == pytest.approx(0.65, abs=1e-6)
    assert np.max(np.abs(t2.wrist[:, 1])) < 1e-9
    assert np.min(t2.wrist[:, 0]) == pytest.approx(-0.65, abs=1e-6)  # forward = −x
    assert np.max(t1.shoulder_deg[:, 1]) == pytest.approx(90.0, abs=0.01)  # type: ignore[index]
    assert np.max(t2.shoulder_deg[:, 0]) == pytest.approx(90.0, abs=0.01)  # type: ignore[index]


def test_test3_goes_front_then_side_then_down_and_ends_at_rest() -> None:
    sim = ArmSimulator(cfg_of("test3"))
    tr = sim.truth_grid(0.0, sim.duration_s)
    i_front = int(np.argmin(tr.wrist[:, 0]))
    i_side = int(np.argmax(tr.wrist[:, 1]))
    assert tr.wrist[i_front] == pytest.approx([-0.65, 0.0, 0.0], abs=1e-6)
    assert tr.wrist[i_side] == pytest.approx([0.0, 0.65, 0.0], abs=1e-6)
    assert tr.t[i_front] < tr.t[i_side]
    assert float(qt.angle_between(tr.q_upper_gb[-1], qt.IDENTITY)) < 1e-9
    # The arm passes horizontally from front to side (a horizontal sweep).
    sweep = (tr.t > tr.t[i_front] + 0.6) & (tr.t < tr.t[i_side] - 0.1)
    assert np.max(np.abs(tr.wrist[sweep, 2])) < 1e-9


def test_motion_is_smooth_across_every_knot_and_reparametrisation() -> None:
    cfg = cfg_of("protocol", sway=0.3, rate_hz=1000.0, free_after=True, duration_s=60.0)
    res = simulate(cfg, with_truth=False)
    for s in res.streams.values():
        # No steps anywhere (1 ms apart): a jump of ω or of the specific force would show
        # as a spike of the second difference; smooth motion keeps it tiny.
        assert np.max(np.abs(np.diff(s.gyr, 2, axis=0))) < 1e-3
        assert np.max(np.abs(np.diff(s.acc, 2, axis=0))) < 1e-2
        assert np.max(np.abs(np.diff(s.gyr[s.t < 43.0], axis=0))) < 0.01  # scripted part


def test_swing_parameters_act_out_calibration_mistakes() -> None:
    base = simulate(cfg_of("swing")).truth
    small = simulate(cfg_of("swing", swing=SwingParams(amplitude_deg=40.0))).truth
    tilted = simulate(cfg_of("swing", swing=SwingParams(plane_tilt_deg=30.0))).truth
    bent = simulate(cfg_of("swing", swing=SwingParams(elbow_bent_deg=60.0))).truth
    fast = simulate(cfg_of("swing", swing=SwingParams(duration_s=1.0)))
    assert base is not None and small is not None and tilted is not None and bent is not None
    assert np.max(base.wrist[:, 1]) == pytest.approx(0.65, abs=1e-6)
    assert np.max(np.abs(base.wrist[:, 0])) < 1e-9
    assert np.degrees(np.arcsin(np.max(small.elbow[:, 1]) / 0.3)) == pytest.approx(40.0, abs=0.01)
    top = int(np.argmax(tilted.wrist[:, 2]))
    # At the top the arm points 30° forward of the side direction.
    az = np.degrees(np.arctan2(-tilted.wrist[top, 0], tilted.wrist[top, 1]))
    assert az == pytest.approx(30.0, abs=0.01)
    assert np.max(bent.elbow_flexion_deg) == pytest.approx(60.0, abs=1e-6)
    assert np.max(base.elbow_flexion_deg) == 0.0
    swing_t = base.t[base.phase == "swing"]
    assert swing_t[0] == pytest.approx(10.0) and swing_t[-1] == pytest.approx(12.99)
    gyr_fast = np.max(np.linalg.norm(fast.streams["upper"].gyr, axis=1))
    assert gyr_fast == pytest.approx(math.radians(1.875 * 90 / 0.5), rel=0.01)


def test_still_sway_moves_the_arm_during_the_still_pose_only() -> None:
    calm = simulate(cfg_of("swing")).truth
    moved = simulate(cfg_of("swing", swing=SwingParams(still_sway_deg=3.0))).truth
    assert calm is not None and moved is not None
    early = moved.t < 9.0
    assert np.std(moved.wrist[early, 0]) > 0.005
    assert np.std(calm.wrist[early, 0]) < 1e-12
    during = (moved.t > 10.5) & (moved.t < 12.5)
    np.testing.assert_allclose(moved.wrist[during], calm.wrist[during], atol=1e-12)


def test_free_movement_stays_within_range_of_motion() -> None:
    sim = ArmSimulator(cfg_of("free", seed=5))
    t = np.arange(0.0, 1800.0, 0.05)
    tr = sim.truth_at(t)
    drive = np.degrees(np.stack([f(t)[0] for f in sim.trajectory.drive], axis=-1))
    eps = 1e-9
    for j, name in enumerate(("shoulder_flexion", "shoulder_abduction", "shoulder_rotation")):
        lo, hi = ROM_DEG[name]
        assert drive[:, j].min() >= lo - eps and drive[:, j].max() <= hi + eps
        assert drive[:, j].max() - drive[:, j].min() > 0.6 * (hi - lo)  # explores the range
    for arr, name in ((tr.elbow_flexion_deg, "elbow_flexion"), (tr.pronation_deg, "pronation")):
        lo, hi = ROM_DEG[name]
        assert arr.min() >= lo - eps and arr.max() <= hi + eps
    speed = np.linalg.norm(sim.ideal("lower", t[::4]).gyr, axis=1)
    # Realistic speeds: mostly tens to a few hundred °/s.
    assert math.radians(20) < np.median(speed) < math.radians(200)
    assert np.percentile(speed, 99.9) < math.radians(900)


def test_flexpron_moves_the_forearm_while_the_upper_arm_stays_low() -> None:
    tr = simulate(cfg_of("flexpron", duration_s=40.0)).truth
    assert tr is not None
    moving = tr.t > 15.0
    assert np.ptp(tr.elbow_flexion_deg[moving]) > 100.0
    assert np.ptp(tr.pronation_deg[moving]) > 100.0
    upper_dir = tr.elbow / 0.3
    assert np.min(-upper_dir[:, 2]) > math.cos(math.radians(15.0))


def test_same_seed_same_movement_other_seed_other_movement() -> None:
    a = ArmSimulator(cfg_of("free", seed=1)).truth_at(np.arange(10.0, 60.0, 0.5))
    b = ArmSimulator(cfg_of("free", seed=1)).truth_at(np.arange(10.0, 60.0, 0.5))
    c = ArmSimulator(cfg_of("free", seed=2)).truth_at(np.arange(10.0, 60.0, 0.5))
    assert np.array_equal(a.wrist, b.wrist)
    assert np.max(np.abs(a.wrist - c.wrist)) > 0.1
