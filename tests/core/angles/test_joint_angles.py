"""Joint angles: conventions on known poses, both arms, and the tracker vs simulator truth."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.joint_angles import (
    ANGLE_COLUMNS,
    AngleState,
    joint_angles,
    mirror_to_right,
)
from threedarm_gui.core.pipeline import TrackerConfig, process_session
from threedarm_gui.sim import MovementSpec, SensorModel, SimConfig, simulate
from threedarm_gui.sim.isb_truth import isb_truth

Array = NDArray[np.float64]
X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def rot(axis: tuple[float, float, float], deg: float) -> Array:
    return np.atleast_2d(qt.from_axis_angle(axis, np.radians(deg)))


def chain(*qs: Array) -> Array:
    out = qs[0]
    for q in qs[1:]:
        out = qt.multiply(out, q)
    return out


def angles_of(
    qu: Array, elbow_deg: float, pron_deg: float, side: str = "right"
) -> dict[str, float]:
    ql = chain(qu, rot(Y, elbow_deg), rot(Z, pron_deg))
    if side == "left":
        qu, ql = mirror_to_right(qu), mirror_to_right(ql)
    return {k: float(v[0]) for k, v in joint_angles(qu, ql, side).as_dict().items()}


def test_known_poses_follow_the_documented_signs() -> None:
    a = angles_of(rot(X, 60.0), 90.0, 40.0)  # right arm abducted 60°, elbow 90°, pronated 40°
    assert a["shoulder_plane"] == pytest.approx(0.0, abs=1e-6)
    assert a["shoulder_elevation"] == pytest.approx(60.0)
    assert a["shoulder_abduction"] == pytest.approx(60.0)
    assert a["shoulder_flexion"] == pytest.approx(0.0, abs=1e-6)
    assert a["elbow_flexion"] == pytest.approx(90.0)
    assert a["forearm_pronation"] == pytest.approx(40.0)
    assert a["elbow_carrying"] == pytest.approx(0.0, abs=1e-6)
    assert a["upper_arm_inclination"] == pytest.approx(60.0)

    b = angles_of(rot(Y, 70.0), 0.0, -30.0)  # forward flexion 70°, supinated 30°
    assert b["shoulder_plane"] == pytest.approx(90.0)
    assert b["shoulder_flexion"] == pytest.approx(70.0)
    assert b["shoulder_elevation"] == pytest.approx(70.0)
    assert b["forearm_pronation"] == pytest.approx(-30.0)

    c = angles_of(rot(Y, -30.0), 0.0, 0.0)  # extension
    assert c["shoulder_flexion"] == pytest.approx(-30.0)
    assert c["shoulder_plane"] == pytest.approx(-90.0)

    d = angles_of(rot(X, 120.0), 0.0, 0.0)  # sideways above the horizontal: abduction 120
    assert d["shoulder_abduction"] == pytest.approx(120.0)
    assert d["shoulder_flexion"] == pytest.approx(0.0, abs=1e-6)

    # Internal rotation positive: the same flexed arm turned about its own axis.
    e0 = angles_of(rot(X, 90.0), 90.0, 0.0)
    e1 = angles_of(chain(rot(X, 90.0), rot(Z, 25.0)), 90.0, 0.0)
    assert e1["shoulder_rotation"] - e0["shoulder_rotation"] == pytest.approx(25.0)
    # Valgus (forearm away from the body, +y for the right arm) is a positive carrying angle.
    f = joint_angles(rot(Z, 0.0), rot(X, 10.0))
    assert float(f.elbow_carrying[0]) == pytest.approx(10.0)


def test_left_arm_mirrored_movement_gives_the_same_angles() -> None:
    rng = np.random.default_rng(3)
    qu = qt.normalize(rng.standard_normal((200, 4)))
    ql = qt.normalize(rng.standard_normal((200, 4)))
    right = joint_angles(qu, ql, "right")
    left = joint_angles(mirror_to_right(qu), mirror_to_right(ql), "left")
    for name, v in right.as_dict().items():
        np.testing.assert_allclose(left.as_dict()[name], v, atol=1e-9, err_msg=name)


def test_gimbal_lock_holds_the_plane_and_keeps_rotation_continuous() -> None:
    # Arm forward at 40°, then down to 2° elevation (still forward), turning about the
    # vertical on the way: the plane is held at 90°, the turn goes into the rotation.
    qs = [rot(Y, 40.0), rot(Y, 5.0), chain(rot(Z, 30.0), rot(Y, 2.0))]
    state = AngleState()
    planes, rots = [], []
    for q in qs:
        a = joint_angles(q, q, state=state)
        planes.append(float(a.shoulder_plane[0]))
        rots.append(float(a.shoulder_rotation[0]))
    assert planes == pytest.approx([90.0, 90.0, 90.0])
    # Y-X-Y gives rotation −90° for pure flexion; the 30° turn about the vertical adds +30.
    assert rots[0] == pytest.approx(-90.0)
    assert rots[2] == pytest.approx(-60.0, abs=0.5)


def _rms(d: Array) -> float:
    d = (d + 180.0) % 360.0 - 180.0
    return float(np.sqrt(np.mean(d**2)))


#: The six ISB angles: the first six ANGLES.csv columns, without ``_deg``.
ISB = tuple(c.removesuffix("_deg") for c in ANGLE_COLUMNS[:6])


@pytest.mark.parametrize(
    ("kind", "duration", "side"),
    [("protocol", None, "right"), ("free", 40.0, "left"), ("flexpron", 40.0, "right")],
)
def test_tracker_angles_match_simulator_truth(kind: str, duration: float | None, side: str) -> None:
    cfg = SimConfig(
        movement=MovementSpec(kind=kind),
        duration_s=duration,
        side=side,
        sensors=SensorModel.ideal(),
        seed=11,
    )
    sim = simulate(cfg)
    assert sim.truth is not None
    res = process_session(sim.streams, TrackerConfig(side=side))
    truth_at = sim.truth.at(res.t)
    truth = isb_truth(truth_at, side)
    est = joint_angles(res.q_upper, res.q_lower, side)
    after = res.t > 10.0
    for name in ISB:
        tv = getattr(truth, name)
        ok = after & np.isfinite(tv)
        if not ok.any():
            continue
        err = _rms(getattr(est, name)[ok] - tv[ok])
        limit = 1.5 if name in ("elbow_flexion", "forearm_pronation") else 2.0
        assert err < limit, f"{kind} {side} {name}: {err:.2f}° rms"
    # Elevation against gravity equals the ISB elevation with the thorax = GB.
    np.testing.assert_allclose(est.upper_arm_inclination, est.shoulder_elevation, atol=1e-6)
    # The clinical angles are the simulator's shoulder flexion/abduction where its
    # scripted branch is unambiguous (not free movement) and away from the arm-sideways lock.
    sd = truth_at.shoulder_deg
    assert sd is not None
    if kind != "free":
        m = after & (np.abs(np.cos(np.radians(sd[:, 1]))) > 0.1)
        assert _rms(est.shoulder_flexion[m] - sd[m, 0]) < 2.0
        assert _rms(est.shoulder_abduction[m] - sd[m, 1]) < 2.0


def test_isb_truth_agrees_with_the_angle_code_on_exact_orientations() -> None:
    cfg = SimConfig(movement=MovementSpec(kind="free"), duration_s=30.0, seed=4, rate_hz=20.0)
    sim = simulate(cfg, with_truth=True)
    assert sim.truth is not None
    tr = sim.truth
    truth = isb_truth(tr)
    est = joint_angles(tr.q_upper_gb, tr.q_lower_gb)
    for name in ISB:
        tv = getattr(truth, name)
        ok = np.isfinite(tv) & (tr.t > 10.0)
        assert _rms(getattr(est, name)[ok] - tv[ok]) < 1e-6, name


def test_clinical_solution_does_not_flip_where_both_are_equal() -> None:
    # The arm raised diagonally, flexion 100° + abduction 80° ≡ flexion −80° + abduction
    # 100° (equal sums), with noise: the reported pair must not jump by 180° back and forth.
    rng = np.random.default_rng(1)
    n = 500
    f = np.radians(100.0 + rng.normal(0.0, 2.0, n))
    a = np.radians(80.0 + rng.normal(0.0, 2.0, n))
    q = qt.multiply(
        qt.from_rotvec(np.outer(f, [0.0, 1.0, 0.0])), qt.from_rotvec(np.outer(a, [1.0, 0.0, 0.0]))
    )
    ang = joint_angles(q, q)
    jumps = np.abs(np.diff(ang.shoulder_flexion)) > 90.0
    assert np.count_nonzero(jumps) == 0


def test_a_long_series_in_blocks_gives_the_one_piece_angles(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The arm goes up and back down to near 0° elevation (the gimbal lock, plane held) at
    # every block boundary, turning about the vertical meanwhile, and raised sideways past
    # the clinical solutions' switch line: the held angles must carry from block to block.
    from threedarm_gui.core import joint_angles as ja
    from threedarm_gui.core import row_blocks

    rng = np.random.default_rng(3)
    n = 5 * 4096 + 123
    i = np.arange(n)
    elev = 0.5 + 120.0 * (1.0 - np.cos(2.0 * np.pi * i / 4096)) / 2.0
    turn = 200.0 * i / n
    z, y = np.array(Z), np.array(Y)
    qu = qt.multiply(
        qt.from_rotvec(np.radians(turn)[:, None] * z), qt.from_rotvec(np.radians(elev)[:, None] * y)
    )
    ql = qt.multiply(qu, qt.from_rotvec(rng.normal(0.0, 0.5, (n, 3))))
    monkeypatch.setattr(row_blocks, "BLOCK_ROWS", 4096)
    for side, second_thread in (("right", True), ("left", True), ("right", False)):
        monkeypatch.setattr(ja.second_thread, "allowed", lambda on=second_thread: on)
        whole = ja._angles(qu, ql, side, AngleState())
        blocked = joint_angles(qu, ql, side)
        assert len(list(row_blocks.row_blocks(n))) == 5
        elev = whole.shoulder_elevation
        assert np.any(elev < ja.GIMBAL_ELEVATION_DEG) and np.any(elev > 30.0)
        for name, col in whole.as_dict().items():
            assert np.array_equal(getattr(blocked, name), col), name
