"""Joint angles from the tracker's segment orientations (ISB and clinical conventions).

Inputs are segment orientations in GB, ``q_upper``/``q_lower`` (N, 4) [w, x, y, z]
(segment → GB; at the calibration pose — arm hanging, palm facing the thigh — both are
the identity). Outputs are in degrees.

**Thorax.** Without a thorax sensor the thorax frame *is* GB, the body frame of the
calibration: the trunk is assumed upright and still. Every angle here is therefore
"humerus relative to the calibration's body frame".

**Left arm.** A left arm is first mirrored into the equivalent right arm (reflection in
the sagittal plane, y → −y: ``M R M`` with ``M = diag(1, −1, 1)``), so both arms give the
same anatomical angles (flexion, abduction, internal rotation, pronation are positive for
either side).

**ISB frames** (Wu et al. 2005, J Biomech 38:981–992). Thorax and segment frames are
re-labelled GB axes: X anterior (−x_GB), Y up (+z_GB; along the segment from its distal
end to its proximal joint), Z to the right (+y_GB, lateral for the right arm).

* Shoulder: humerus relative to thorax, Y-X-Y: ``R = Ry(plane) Rx(−elevation) Ry(rotation)``.
  ``shoulder_plane_deg``: plane of elevation, 0 = abduction in the coronal plane, 90 =
  forward flexion, −90 = extension (arm backwards); ``shoulder_elevation_deg`` ≥ 0: the
  angle between the humerus and the thorax's downward vertical (ISB's second rotation is
  negative for elevation; we report its magnitude); ``shoulder_rotation_deg``: axial
  rotation, internal rotation positive.
  *Gimbal lock*: at 0° elevation plane and rotation are one rotation about the vertical,
  and near it the plane is dominated by noise. Below ``GIMBAL_ELEVATION_DEG`` the plane of
  elevation is **held** at its last value from above the threshold (0 before any), and the
  axial rotation is computed relative to that held plane, so it stays continuous and
  carries the whole turn about the vertical (Phadke et al. 2011 discuss X-Z-Y instead).
* Elbow: forearm relative to humerus, Z-X-Y: ``R = Rz(flexion) Rx(−carrying) Ry(pronation)``.
  ``elbow_flexion_deg``: 0 straight, flexion positive (hyperextension negative);
  ``elbow_carrying_deg``: rotation about the floating axis, positive valgus (forearm
  deviating away from the body); ``forearm_pronation_deg``: 0 at the still pose's neutral
  (palm facing the thigh), pronation positive, supination negative.

**Clinical planar angles** (what a goniometer reads; both 0 with the arm hanging):
``shoulder_flexion_deg`` and ``shoulder_abduction_deg`` are the first two angles of the
humerus direction in the order flexion (about the body's left-right axis) then abduction
(about the rotated forward axis) — the convention of the simulator's shoulder joint. Of
the two equivalent solutions the one with the smaller ``|flexion| + |abduction|`` is
reported (arm raised sideways 120° reads abduction 120°, not flexion 180° + abduction 60°),
with a hysteresis of ``PLANAR_HYSTERESIS_DEG`` so that it does not flip back and forth
where both are about equal (e.g. the arm raised diagonally, flexion 100° + abduction 80°
or flexion −80° + abduction 100°).
With the arm pointing sideways (|cos abduction| < ``GIMBAL_COS``) flexion is undefined and
is held at its last value. Extension and adduction are negative.

**Upper-arm inclination** (``upper_arm_inclination_deg``): angle between the upper arm and
the downward vertical. It uses only the segment's tilt, which the tracker gets from
gravity: no heading, no thorax. With the trunk upright it equals the ISB elevation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core import second_thread
from threedarm_gui.core.row_blocks import row_blocks

Array = NDArray[np.float64]

#: Below this elevation (deg) the ISB plane of elevation is held (gimbal lock of Y-X-Y).
GIMBAL_ELEVATION_DEG = 10.0
#: |cos(abduction)| below which the clinical flexion is held (arm pointing sideways).
GIMBAL_COS = 0.05
#: The clinical solution switches when the other is smaller by this much (deg, summed).
PLANAR_HYSTERESIS_DEG = 30.0

#: ANGLES.csv columns after ``t``, in order (degrees; contract).
ANGLE_COLUMNS: tuple[str, ...] = (
    "shoulder_plane_deg",
    "shoulder_elevation_deg",
    "shoulder_rotation_deg",
    "elbow_flexion_deg",
    "elbow_carrying_deg",
    "forearm_pronation_deg",
    "shoulder_flexion_deg",
    "shoulder_abduction_deg",
    "upper_arm_inclination_deg",
)

THORAX_NOTE = (
    "Thorax frame = the calibration's body frame (GB): no thorax sensor, trunk assumed "
    "upright and still."
)


@dataclass
class JointAngles:
    """Angles (deg) at N samples; field names are the ``ANGLES.csv`` columns without ``_deg``."""

    shoulder_plane: Array
    shoulder_elevation: Array
    shoulder_rotation: Array
    elbow_flexion: Array
    elbow_carrying: Array
    forearm_pronation: Array
    shoulder_flexion: Array
    shoulder_abduction: Array
    upper_arm_inclination: Array

    def columns(self) -> list[Array]:
        """The arrays in ``ANGLE_COLUMNS`` order."""
        return [getattr(self, c.removesuffix("_deg")) for c in ANGLE_COLUMNS]

    def as_dict(self) -> dict[str, Array]:
        """``{name without _deg: (N,) array}`` in column order."""
        return {
            c.removesuffix("_deg"): getattr(self, c.removesuffix("_deg")) for c in ANGLE_COLUMNS
        }

    def __len__(self) -> int:
        return int(self.shoulder_elevation.shape[0])


@dataclass
class AngleState:
    """What the held (gimbal-lock) angles carry from one chunk to the next, deg."""

    shoulder_plane_deg: float = 0.0
    shoulder_flexion_deg: float = 0.0
    #: Which of the two clinical (flexion, abduction) solutions was reported last.
    planar_first_solution: bool = True


def mirror_to_right(q: ArrayLike) -> Array:
    """Orientation(s) (..., 4) of a left-arm segment as the mirrored right-arm one (M R M)."""
    out: Array = qt.as_quat(q) * np.array([1.0, -1.0, 1.0, -1.0])
    return out


def _wrap_deg(x: Array) -> Array:
    out: Array = (x + 180.0) % 360.0 - 180.0
    return out


def _hold(values: Array, valid: NDArray[np.bool_], initial: float) -> Array:
    """``values`` where ``valid``, else the last valid value before (``initial`` if none)."""
    n = values.shape[0]
    idx = np.where(valid, np.arange(n), -1)
    np.maximum.accumulate(idx, out=idx)
    out: Array = np.where(idx >= 0, values[np.maximum(idx, 0)], initial)
    return out


class RotationElements:
    """Elements of the rotation matrices of ``q`` (N, 4) (segment → GB), computed on demand
    (a whole (N, 3, 3) stack costs more than the few elements each angle needs).

    ``gb(i, j)`` is ``R[i, j]``; ``isb(i, j)`` the element of ``C R Cᵀ`` in ISB axes, where
    ``C`` is the signed permutation X = −x, Y = z, Z = y.
    """

    _PERM = (0, 2, 1)
    _SIGN = (-1.0, 1.0, 1.0)

    def __init__(self, q: ArrayLike) -> None:
        qn = qt.normalize(np.atleast_2d(qt.as_quat(q)))
        w, x, y, z = (np.ascontiguousarray(qn[:, k]) for k in range(4))
        self._q = (w, x, y, z)

    def gb(self, i: int, j: int) -> Array:
        w, x, y, z = self._q
        v = (x, y, z)
        if i == j:
            a, b = (v[k] for k in range(3) if k != i)
            out: Array = 1.0 - 2.0 * (a * a + b * b)
            return out
        k = 3 - i - j  # the third axis
        sign = 1.0 if (j - i) % 3 == 1 else -1.0  # R[i, j] = 2(v_i v_j ∓ w v_k)
        out = 2.0 * (v[i] * v[j] - sign * w * v[k])
        return out

    def isb(self, i: int, j: int) -> Array:
        s = self._SIGN[i] * self._SIGN[j]
        r = self.gb(self._PERM[i], self._PERM[j])
        out: Array = r if s > 0 else -r
        return out


def shoulder_isb_deg(
    q_upper: ArrayLike, state: AngleState | None = None
) -> tuple[Array, Array, Array]:
    """ISB thoracohumeral Y-X-Y angles (plane, elevation, rotation), each (N,) deg.

    ``q_upper`` (N, 4): right-arm (or mirrored) humerus orientation in GB. ``state`` (updated
    in place) carries the held plane across chunks (module doc: gimbal lock).
    """
    st = state if state is not None else AngleState()
    r = RotationElements(q_upper)
    elev = np.degrees(np.arccos(np.clip(r.isb(1, 1), -1.0, 1.0)))
    # Second column = R·Y = (−sin a sin e, cos e, −cos a sin e) with e ≥ 0.
    plane_raw = np.degrees(np.arctan2(-r.isb(0, 1), -r.isb(2, 1)))
    ok = elev >= GIMBAL_ELEVATION_DEG
    plane = _hold(plane_raw, ok, st.shoulder_plane_deg)
    if plane.size:
        st.shoulder_plane_deg = float(plane[-1])
    # Residual Ry(rotation) = Rx(−e)ᵀ Ry(a)ᵀ R: exact off the lock, the best turn about the
    # humerus relative to the held plane on it.
    # Row 0 of Rx(−e)ᵀ Ry(a)ᵀ is (cos a, 0, −sin a): the elevation drops out.
    a = np.radians(plane)
    ca, sa = np.cos(a), np.sin(a)
    m00 = ca * r.isb(0, 0) - sa * r.isb(2, 0)
    m02 = ca * r.isb(0, 2) - sa * r.isb(2, 2)
    rot = np.degrees(np.arctan2(m02, m00))
    # Both come from arctan2 (or hold its values): already within (−180°, 180°].
    return plane, elev, rot


def elbow_isb_deg(q_upper: ArrayLike, q_lower: ArrayLike) -> tuple[Array, Array, Array]:
    """ISB elbow Z-X-Y angles (flexion, carrying, pronation), each (N,) deg.

    ``R = Rz(α) Rx(β) Ry(γ)`` of the forearm in the humerus (ISB axes): R[2,1] = sin β,
    R[0,1] = −sin α cos β, R[1,1] = cos α cos β, R[2,0] = −cos β sin γ, R[2,2] = cos β cos γ.
    Carrying angle = −β (valgus positive); its gimbal lock (β = ±90°) is outside any elbow.
    """
    rel = qt.multiply(qt.conjugate(np.atleast_2d(q_upper)), np.atleast_2d(q_lower))
    r = RotationElements(rel)
    beta = np.arcsin(np.clip(r.isb(2, 1), -1.0, 1.0))
    flex = np.degrees(np.arctan2(-r.isb(0, 1), r.isb(1, 1)))
    pron = np.degrees(np.arctan2(-r.isb(2, 0), r.isb(2, 2)))
    return flex, -np.degrees(beta), pron


def shoulder_planar_deg(q_upper: ArrayLike, state: AngleState | None = None) -> tuple[Array, Array]:
    """Clinical (flexion, abduction), each (N,) deg, of the humerus direction (module doc).

    The elbow direction ``d = R·(0, 0, −1) = (−cos a sin f, sin a, −cos a cos f)`` for
    flexion f about y then abduction a about the rotated x.
    """
    st = state if state is not None else AngleState()
    r = RotationElements(q_upper)
    # d = −(third column of R).
    a1 = np.degrees(np.arcsin(np.clip(-r.gb(1, 2), -1.0, 1.0)))
    f1 = np.degrees(np.arctan2(r.gb(0, 2), r.gb(2, 2)))
    # The other solution (f + 180°, 180° − a), wrapped into (−180°, 180°].
    a2 = np.where(a1 >= 0.0, 180.0 - a1, -180.0 - a1)
    f2 = np.where(f1 <= 0.0, f1 + 180.0, f1 - 180.0)
    # Switch solution only when the other is clearly smaller (hysteresis): on the line
    # where both are equal a solution chosen sample by sample would flip by 180°.
    excess = np.abs(f1) + np.abs(a1) - (np.abs(f2) + np.abs(a2))
    decided = np.abs(excess) > PLANAR_HYSTERESIS_DEG
    first = _hold((excess < 0).astype(np.float64), decided, float(st.planar_first_solution)) > 0.5
    if first.size:
        st.planar_first_solution = bool(first[-1])
    abd = np.where(first, a1, a2)
    flex_raw = np.where(first, f1, f2)
    ok = np.abs(np.cos(np.radians(abd))) >= GIMBAL_COS
    flex = _hold(flex_raw, ok, st.shoulder_flexion_deg)
    if flex.size:
        st.shoulder_flexion_deg = float(flex[-1])
    return flex, abd


def upper_arm_inclination_deg(q_upper: ArrayLike) -> Array:
    """Angle (N,) deg between the upper arm and the downward vertical (tilt only)."""
    # −z_segment in GB is (−R[0,2], −R[1,2], −R[2,2]); its angle to (0, 0, −1):
    r22 = RotationElements(q_upper).gb(2, 2)
    out: Array = np.degrees(np.arccos(np.clip(r22, -1.0, 1.0)))
    return out


def joint_angles(
    q_upper: ArrayLike, q_lower: ArrayLike, side: str = "right", state: AngleState | None = None
) -> JointAngles:
    """All angles of the module doc for N samples of segment orientations (N, 4) in GB.

    ``side``: ``right`` or ``left`` (a left arm is mirrored first). ``state`` carries the held
    angles when a long session is processed in chunks or live (updated in place).
    """
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    qu = np.atleast_2d(qt.as_quat(q_upper))
    ql = np.atleast_2d(qt.as_quat(q_lower))
    if qu.shape != ql.shape:
        raise ValueError(f"q_upper {qu.shape} and q_lower {ql.shape} differ in shape")
    st = state if state is not None else AngleState()
    n = qu.shape[0]
    blocks = list(row_blocks(n))
    if len(blocks) == 1:
        return _angles(qu, ql, side, st)
    # A long session block by block, the held angles carried in ``st`` as between the
    # chunks of a live session: the same values, temporaries one block long. The ISB
    # shoulder angles run in a second thread where allowed (numpy's loops release the
    # GIL): they hold ``st.shoulder_plane_deg`` only, the clinical pair its own fields,
    # the rest nothing.
    out = JointAngles(*(np.empty(n) for _ in ANGLE_COLUMNS))

    def right(q: Array) -> Array:
        return mirror_to_right(q) if side == "left" else q

    def isb_shoulder() -> None:  # (and the inclination: about half of the work each)
        for b in blocks:
            u = right(qu[b])
            isb = shoulder_isb_deg(u, st)
            out.shoulder_plane[b], out.shoulder_elevation[b], out.shoulder_rotation[b] = isb
            out.upper_arm_inclination[b] = upper_arm_inclination_deg(u)

    def the_rest() -> None:
        for b in blocks:
            u, lo = right(qu[b]), right(ql[b])
            elbow = elbow_isb_deg(u, lo)
            out.elbow_flexion[b], out.elbow_carrying[b], out.forearm_pronation[b] = elbow
            out.shoulder_flexion[b], out.shoulder_abduction[b] = shoulder_planar_deg(u, st)

    if not second_thread.allowed():
        isb_shoulder()
        the_rest()
        return out
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="joint-angles") as pool:
        shoulder = pool.submit(isb_shoulder)
        the_rest()
        shoulder.result()
    return out


def _angles(qu: Array, ql: Array, side: str, st: AngleState) -> JointAngles:
    """:func:`joint_angles` of (N, 4) arrays in one piece."""
    if side == "left":
        qu, ql = mirror_to_right(qu), mirror_to_right(ql)
    plane, elev, rot = shoulder_isb_deg(qu, st)
    flex, carry, pron = elbow_isb_deg(qu, ql)
    sflex, sabd = shoulder_planar_deg(qu, st)
    return JointAngles(
        shoulder_plane=plane,
        shoulder_elevation=elev,
        shoulder_rotation=rot,
        elbow_flexion=flex,
        elbow_carrying=carry,
        forearm_pronation=pron,
        shoulder_flexion=sflex,
        shoulder_abduction=sabd,
        upper_arm_inclination=upper_arm_inclination_deg(qu),
    )
