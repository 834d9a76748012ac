"""Scripted and random arm movements as joint-angle trajectories (right-arm convention).

Shoulder chain (right arm; ``arm`` mirrors the axes for a left arm), from GB to the
upper-arm frame::

    q_upper_GB = Rx(g₁) ⊗ Rz(g₂) ⊗ Ry(flexion) ⊗ Rx(abduction) ⊗ Rz(rotation) ⊗ sway

``flexion`` (forward, about y), ``abduction`` (to the side, about x) and ``rotation``
(about the humerus) are the shoulder joint angles (intrinsic Y-X-Z). ``g₁`` (a coronal
descent about GB x) and ``g₂`` (a horizontal sweep about GB z) are zero except in Test 3
and for a tilted swing plane. ``sway`` is three small body-axis rotations (physiological
sway). Elbow: ``Ry(elbow flexion) ⊗ Rz(pronation)``.

Every movement starts with the still pose (arm hanging, all angles 0) for ``still_s``.
Scripted moves are minimum-jerk point-to-point segments (C2, rest at each via point).
Phase labels: ``still`` (arm down at rest), ``swing`` (calibration swing), ``moving``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.sim.angles import (
    AngleFn,
    Constant,
    MinJerkPath,
    Scaled,
    Squashed,
    Sum,
    SumOfSines,
    ramp,
)
from threedarm_gui.sim.arm import X_AXIS, Y_AXIS, Z_AXIS, Factor

Array = NDArray[np.float64]

MOVEMENTS: tuple[str, ...] = (
    "still",
    "test1",
    "test2",
    "test3",
    "protocol",
    "swing",
    "free",
    "flexpron",
    "imu_poses",
)
PHASES: tuple[str, ...] = ("still", "swing", "moving")

#: Range of motion (deg) used by ``free``: shoulder flexion, abduction, rotation, elbow
#: flexion, pronation.
ROM_DEG: dict[str, tuple[float, float]] = {
    "shoulder_flexion": (-50.0, 170.0),
    "shoulder_abduction": (0.0, 160.0),
    "shoulder_rotation": (-60.0, 80.0),
    "elbow_flexion": (0.0, 145.0),
    "pronation": (-80.0, 80.0),
}

#: |cos(abduction)| below which reported shoulder flexion is the nominal one (≈ 3°).
GIMBAL_COS = 0.05
#: Seed sub-stream of the movement's own randomness (see ``simulate.seed_stream``).
MOVEMENT_STREAM = 7


@dataclass(frozen=True)
class SwingParams:
    """The chapter-4 calibration swing, with the knobs that act out calibration mistakes.

    ``amplitude_deg``: peak abduction (90 = arm horizontal); ``duration_s``: out and back;
    ``plane_tilt_deg``: swing plane turned about the vertical, positive = forward of the
    coronal plane; ``elbow_bent_deg``: elbow flexion reached at the top of the swing (0 =
    straight arm); ``still_sway_deg``: extra rms sway (deg) during the still poses
    (subject moving while they should stand still); ``still_after_s``: still pose after.
    """

    amplitude_deg: float = 90.0
    duration_s: float = 3.0
    plane_tilt_deg: float = 0.0
    elbow_bent_deg: float = 0.0
    still_sway_deg: float = 0.0
    still_after_s: float = 5.0


@dataclass(frozen=True)
class MovementSpec:
    """Which movement to act out.

    ``kind``: one of ``MOVEMENTS``; ``still_s``: initial still pose, s; ``sway_deg``: rms
    physiological sway of every joint during scripted parts (0 = none); ``swing``: the
    swing's parameters; ``free_after``: after a scripted movement, continue with free
    movement forever (demo mode: calibration then free); ``free_speed``: scales the
    frequencies (so the speeds) of free movement.
    """

    kind: str = "protocol"
    still_s: float = 10.0
    sway_deg: float = 0.2
    swing: SwingParams = field(default_factory=SwingParams)
    free_after: bool = False
    free_speed: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in MOVEMENTS:
            raise ValueError(f"unknown movement {self.kind!r}; choose from {', '.join(MOVEMENTS)}")
        if self.still_s < 0:
            raise ValueError("still_s must be ≥ 0")


@dataclass(frozen=True)
class Trajectory:
    """A movement in right-arm convention.

    ``shoulder``: factors GB → upper arm; ``elbow``: factors upper arm → forearm;
    ``drive``: the nominal (flexion, abduction, rotation) shoulder angles, used to pick
    the Euler branch when reporting; ``phases``: (start time s, label), increasing;
    ``script_end_s``: natural end of the movement (None: unbounded).
    """

    shoulder: tuple[Factor, ...]
    elbow: tuple[Factor, ...]
    drive: tuple[AngleFn, AngleFn, AngleFn]
    phases: tuple[tuple[float, str], ...]
    script_end_s: float | None

    def phase_at(self, t: Array) -> NDArray[np.str_]:
        """Phase label per time ``t`` (N,)."""
        starts = np.array([p[0] for p in self.phases])
        labels = np.array([p[1] for p in self.phases])
        i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        out: NDArray[np.str_] = labels[i]
        return out


CHANNELS = ("g1", "g2", "flex", "abd", "rot", "elbow", "pron")


class _Script:
    """Collects minimum-jerk knots per channel while a time cursor advances."""

    def __init__(self, t0: float) -> None:
        self.t = t0
        self.value = dict.fromkeys(CHANNELS, 0.0)
        self.knots: dict[str, list[tuple[float, float]]] = {c: [(0.0, 0.0)] for c in CHANNELS}
        self.phases: list[tuple[float, str]] = [(0.0, "still")]

    def label(self, name: str) -> None:
        if self.phases[-1][1] != name:
            self.phases.append((self.t, name))

    def move(self, duration_s: float, **targets_deg: float) -> None:
        for ch, target in targets_deg.items():
            self.knots[ch].append((self.t, self.value[ch]))
            self.knots[ch].append((self.t + duration_s, math.radians(target)))
            self.value[ch] = math.radians(target)
        self.t += duration_s

    def hold(self, duration_s: float) -> None:
        self.t += duration_s

    def jump(self, **targets_deg: float) -> None:
        """Re-parametrise instantly; only valid at rest with the same physical pose."""
        for ch, target in targets_deg.items():
            self.knots[ch].append((self.t, self.value[ch]))
            self.knots[ch].append((self.t, math.radians(target)))
            self.value[ch] = math.radians(target)

    def paths(self) -> dict[str, AngleFn]:
        return {
            c: MinJerkPath(tuple(k[0] for k in ks), tuple(k[1] for k in ks))
            for c, ks in self.knots.items()
        }


def _test1(s: _Script) -> None:
    s.label("moving")
    s.move(2.5, abd=90.0)
    s.hold(1.0)
    s.move(2.5, abd=0.0)
    s.label("still")
    s.hold(3.0)


def _test2(s: _Script) -> None:
    s.label("moving")
    s.move(2.5, flex=90.0)
    s.hold(1.0)
    s.move(2.5, flex=0.0)
    s.label("still")
    s.hold(3.0)


def test3_untwist_deg() -> float:
    """Humeral rotation (deg) that brings Test 3 back to the start pose.

    Flexion 90°, horizontal sweep 90° to the side, coronal descent 90° leaves the humerus
    turned about its own axis (Codman's paradox); the subject untwists during the descent.
    """
    q = qt.multiply(
        qt.multiply(
            qt.from_axis_angle(X_AXIS, math.radians(-90.0)),
            qt.from_axis_angle(Z_AXIS, math.radians(-90.0)),
        ),
        qt.from_axis_angle(Y_AXIS, math.radians(90.0)),
    )
    rv = qt.to_rotvec(q)
    return -math.degrees(float(rv[2]))


def _test3(s: _Script) -> None:
    s.label("moving")
    s.move(2.5, flex=90.0)
    s.hold(0.5)
    s.move(2.5, g2=-90.0)
    s.hold(0.5)
    s.move(2.5, g1=-90.0, rot=test3_untwist_deg())
    s.label("still")
    s.hold(0.5)
    # At rest in the start pose: return the parametrisation to all zeros.
    s.jump(g1=0.0, g2=0.0, flex=0.0, rot=0.0)
    s.hold(2.5)


def _swing(s: _Script, p: SwingParams) -> None:
    s.label("swing")
    half = p.duration_s / 2.0
    # A tilted plane: Rz(β) Rx(a) Rz(−β) turns about the horizontal axis Rz(β)·x.
    s.move(0.0, g2=p.plane_tilt_deg, rot=-p.plane_tilt_deg)
    s.move(half, abd=p.amplitude_deg, elbow=p.elbow_bent_deg)
    s.move(half, abd=0.0, elbow=0.0)
    s.label("still")
    s.move(0.0, g2=0.0, rot=0.0)
    s.hold(p.still_after_s)


#: Poses of ``imu_poses`` (deg): shoulder flexion, abduction, rotation, elbow flexion,
#: pronation. Chosen so that gravity points in many directions in both sensors' frames.
IMU_POSES_DEG: tuple[tuple[float, float, float, float, float], ...] = (
    (90.0, 0.0, 0.0, 0.0, 0.0),
    (90.0, 0.0, 60.0, 90.0, 60.0),
    (90.0, 0.0, -50.0, 45.0, -70.0),
    (0.0, 90.0, 0.0, 0.0, 0.0),
    (0.0, 90.0, 70.0, 90.0, -60.0),
    (0.0, 90.0, -50.0, 120.0, 70.0),
    (165.0, 0.0, 0.0, 30.0, 0.0),
    (165.0, 0.0, 60.0, 100.0, -70.0),
    (-45.0, 0.0, 30.0, 90.0, 70.0),
    (-45.0, 0.0, -40.0, 20.0, -50.0),
    (45.0, 60.0, 75.0, 140.0, 0.0),
    (0.0, 30.0, -60.0, 140.0, 75.0),
    (120.0, 30.0, 20.0, 60.0, -75.0),
    (0.0, 0.0, 70.0, 90.0, 0.0),
    (0.0, 0.0, -55.0, 90.0, 70.0),
    (60.0, 120.0, 40.0, 10.0, 30.0),
)


def _imu_poses(s: _Script, move_s: float = 2.0, hold_s: float = 2.5) -> None:
    """The sensor-error calibration poses: each held still, then back to the still pose."""
    s.label("moving")
    for flex, abd, rot, elbow, pron in IMU_POSES_DEG:
        s.move(move_s, flex=flex, abd=abd, rot=rot, elbow=elbow, pron=pron)
        s.hold(hold_s)
    s.move(move_s, flex=0.0, abd=0.0, rot=0.0, elbow=0.0, pron=0.0)
    s.label("still")
    s.hold(hold_s)


def _still_window(phases: list[tuple[float, str]], end_s: float | None) -> AngleFn:
    """Weight 1 during ``still`` phases and 0 otherwise, with 0.3 s min-jerk edges."""
    knots: list[tuple[float, float]] = [(0.0, 1.0)]
    edge = 0.3
    for i, (t0, name) in enumerate(phases):
        if i == 0:
            continue
        w = 1.0 if name == "still" else 0.0
        prev = knots[-1][1]
        if w != prev:
            start = t0 - edge if w == 0.0 else t0
            knots.append((max(start, knots[-1][0]), prev))
            knots.append((max(start, knots[-1][0]) + edge, w))
    del end_s
    return MinJerkPath(tuple(k[0] for k in knots), tuple(k[1] for k in knots))


def _sway(rng: np.random.Generator, rms_deg: float) -> AngleFn:
    if rms_deg <= 0:
        return Constant(0.0)
    return SumOfSines.random(rng, math.radians(rms_deg), 0.08, 1.2, n=5)


def _free(rng: np.random.Generator, t0: float, speed: float) -> dict[str, AngleFn]:
    """Band-limited random joint angles inside ROM, faded in from rest over 2 s at ``t0``."""
    w = ramp(t0, 2.0)
    out: dict[str, AngleFn] = {}
    names = {
        "flex": "shoulder_flexion",
        "abd": "shoulder_abduction",
        "rot": "shoulder_rotation",
        "elbow": "elbow_flexion",
        "pron": "pronation",
    }
    for ch, rom in names.items():
        lo, hi = (math.radians(v) for v in ROM_DEG[rom])
        inner = SumOfSines.random(rng, 1.1, 0.03 * speed, 0.35 * speed, n=6)
        # Both the free signal and the rest pose (0) lie inside the ROM, so does the blend.
        out[ch] = Scaled(w, Squashed(0.5 * (lo + hi), 0.5 * (hi - lo), inner))
    return out


def _flexpron(rng: np.random.Generator, t0: float) -> dict[str, AngleFn]:
    w = ramp(t0, 2.0)
    f1 = float(rng.uniform(0.2, 0.35))
    f2 = float(rng.uniform(0.25, 0.5))
    amp = math.radians(65.0)
    # elbow = 65°·(1 − cos 2πf₁(t − t0)): 0..130°; pronation = 70°·sin 2πf₂(t − t0).
    elbow = Sum((Constant(amp), SumOfSines((-amp,), (f1,), (math.pi / 2 - 2 * math.pi * f1 * t0,))))
    pron = SumOfSines((math.radians(70.0),), (f2,), (-2 * math.pi * f2 * t0,))
    return {
        "elbow": Scaled(w, elbow),
        "pron": Scaled(w, pron),
        "flex": Scaled(w, SumOfSines.random(rng, math.radians(4.0), 0.02, 0.1, n=3)),
        "rot": Scaled(w, SumOfSines.random(rng, math.radians(4.0), 0.02, 0.1, n=3)),
    }


def build_trajectory(spec: MovementSpec, rng: np.random.Generator) -> Trajectory:
    """The trajectory of ``spec`` (right-arm axes); ``rng`` draws sway and free motion."""
    s = _Script(spec.still_s)
    s.hold(0.0)
    kind = spec.kind
    if kind in ("test1", "protocol"):
        _test1(s)
    if kind == "protocol":
        s.hold(2.0)
    if kind in ("test2", "protocol"):
        _test2(s)
    if kind == "protocol":
        s.hold(2.0)
    if kind in ("test3", "protocol"):
        _test3(s)
    if kind == "swing":
        _swing(s, spec.swing)
    if kind == "imu_poses":
        _imu_poses(s)
    script_end: float | None = s.t
    paths = s.paths()
    phases = list(s.phases)

    # Draw in a fixed order so a given seed always gives the same movement.
    sway = {c: _sway(rng, spec.sway_deg) for c in ("flex", "abd", "rot", "elbow", "pron")}
    still_sway_rms = spec.swing.still_sway_deg if kind == "swing" else 0.0
    still_extra = {c: _sway(rng, still_sway_rms) for c in ("flex", "abd", "rot")}

    free_start: float | None = None
    extra: dict[str, AngleFn] = {}
    if kind in ("free", "flexpron"):
        free_start = spec.still_s
        script_end = None
        extra = _free(rng, spec.still_s, spec.free_speed) if kind == "free" else {}
        if kind == "flexpron":
            extra = _flexpron(rng, spec.still_s)
        phases.append((spec.still_s, "moving"))
    elif spec.free_after:
        assert script_end is not None
        free_start = script_end
        extra = _free(rng, script_end, spec.free_speed)
        phases.append((script_end, "moving"))
        script_end = None

    # Sway fades out while free movement takes over (free motion is its own variation).
    sway_weight: AngleFn = Constant(1.0)
    if free_start is not None:
        sway_weight = MinJerkPath((free_start, free_start + 2.0), (1.0, 0.0))
    still_w = _still_window(phases, script_end)

    def chan(c: str) -> AngleFn:
        parts: list[AngleFn] = [paths[c]]
        if c in extra:
            parts.append(extra[c])
        return Sum(tuple(parts))

    def sway_of(c: str) -> AngleFn:
        parts: list[AngleFn] = [Scaled(sway_weight, sway[c])]
        if c in still_extra and still_sway_rms > 0:
            parts.append(Scaled(still_w, still_extra[c]))
        return Sum(tuple(parts))

    shoulder = (
        Factor(X_AXIS, chan("g1")),
        Factor(Z_AXIS, chan("g2")),
        Factor(Y_AXIS, chan("flex")),
        Factor(X_AXIS, chan("abd")),
        Factor(Z_AXIS, chan("rot")),
        Factor(Y_AXIS, sway_of("flex")),
        Factor(X_AXIS, sway_of("abd")),
        Factor(Z_AXIS, sway_of("rot")),
    )
    elbow = (
        Factor(Y_AXIS, Sum((chan("elbow"), sway_of("elbow")))),
        Factor(Z_AXIS, Sum((chan("pron"), sway_of("pron")))),
    )
    return Trajectory(
        shoulder=shoulder,
        elbow=elbow,
        drive=(chan("flex"), chan("abd"), chan("rot")),
        phases=tuple(phases),
        script_end_s=script_end,
    )


def _wrap(x: Array) -> Array:
    """Angles (rad) wrapped into [−π, π)."""
    out: Array = (x + np.pi) % (2 * np.pi) - np.pi
    return out


def shoulder_angles(q_upper_gb: Array, drive: Array) -> Array:
    """Shoulder (flexion, abduction, rotation) rad (N, 3): intrinsic Y-X-Z angles of
    ``q_upper_gb`` (N, 4) (right-arm convention), on the branch nearest ``drive`` (N, 3).
    """
    r = qt.to_matrix(q_upper_gb)
    a1 = np.arcsin(np.clip(-r[:, 1, 2], -1.0, 1.0))
    a2 = np.pi - a1
    abd = np.where(np.abs(_wrap(a1 - drive[:, 1])) <= np.abs(_wrap(a2 - drive[:, 1])), a1, a2)
    ca = np.cos(abd)
    sg = np.where(ca >= 0, 1.0, -1.0)
    # Near gimbal lock (arm pointing sideways) flexion and rotation are ill-defined apart;
    # keep the nominal flexion there and put the rest into rotation.
    flex = np.where(
        np.abs(ca) > GIMBAL_COS, np.arctan2(sg * r[:, 0, 2], sg * r[:, 2, 2]), drive[:, 0]
    )
    # Rotation from the residual Rz(rot) = Rx(abd)ᵀ Ry(flex)ᵀ R: valid even at gimbal lock.
    q_fa = qt.multiply(qt.from_axis_angle(Y_AXIS, flex), qt.from_axis_angle(X_AXIS, abd))
    res = qt.to_matrix(qt.multiply(qt.conjugate(q_fa), q_upper_gb))
    rot = np.arctan2(res[:, 1, 0], res[:, 0, 0])
    return np.stack([_wrap(flex), _wrap(abd), _wrap(rot)], axis=-1)
