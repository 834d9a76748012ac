"""Memory layout of the EKF kernel's flat vectors, each one ordered list of named blocks.

The compiled kernel (``core.arm_ekf``) works on flat float arrays (numba wants those): the
state ``x``, the calibration and parameter vectors, and the auxiliary vector that holds the
helpers' state and the scratch space. Each layout below is an ``IntEnum`` whose members are
declared ``NAME = size`` in storage order; a member's value is the offset of its block. So
adding a block is one line, and every offset follows from the sizes. numba reads ``IntEnum``
members as integer constants, so the kernel indexes ``aux[Aux.QGB + 4 * k]`` at no cost.
"""

from __future__ import annotations

from enum import IntEnum


class Blocks(IntEnum):
    """Base of the layouts: ``NAME = size`` members get the offset of their block as value."""

    size: int

    def __new__(cls, size: int) -> Blocks:
        offset = sum(m.size for m in cls.__members__.values())  # blocks declared so far
        obj = int.__new__(cls, offset)
        obj._value_ = offset
        obj.size = size
        return obj


def total(layout: type[Blocks]) -> int:
    """Length of the vector a layout describes."""
    return sum(m.size for m in layout)


class State(Blocks):
    """The EKF state ``x``: segment orientations ``q_GB_seg`` [w, x, y, z] (unit quaternions)."""

    Q_U = 4  # upper arm
    Q_L = 4  # forearm


N_STATE = total(State)


class Param(Blocks):
    """The tuning vector (see ``ArmEkfParams``), one entry each."""

    GYRO_NOISE = 1  # gyro white-noise density, rad/s/√Hz
    BIAS_SIGMA = 1  # residual gyro bias, rad/s
    SIGMA_Q = 1  # TRIAD quaternion noise at rest
    SIGMA_C = 1  # elbow constraint noise (≈ rad)
    ACC_TOL = 1  # m/s², TRIAD noise growth with residual acceleration
    GYR_TOL = 1  # rad/s, TRIAD noise growth with rotation rate
    MAG_NORM_TOL = 1  # fraction, field norm gate
    MAG_DIP_TOL = 1  # rad, field dip gate
    USE_CONSTRAINT = 1  # flags are 0.0 / 1.0
    COMPENSATE = 1
    USE_MAG = 1
    LP_B0 = 1  # accelerometer low-pass coefficients
    LP_B1 = 1
    LP_A1 = 1
    USE_LP = 1
    P0 = 1  # initial state variance
    SIGMA_H = 1  # heading (magnetometer TRIAD) noise
    HI_TAU = 1  # s, hard-iron fit memory
    HI_EXCITATION = 1  # minimum field spread (fraction of |B|) on every axis
    USE_HI = 1
    NORM_TOL_HI = 1  # gates once the hard iron is known
    DIP_TOL_HI = 1
    GAP_S = 1  # s, a step longer than this is a gap: coasted, then one normal step
    COAST_NOISE = 1  # rad/√s, orientation random walk while a sensor is missing
    HOLD_S = 1  # s, a missing gyro sample reuses the last rate for this long, then zero
    REACQUIRE_S = 1  # s, longest a coasted heading waits for a magnetometer fix
    RESTART_SIGMA = 1  # rad, uncertainty of a segment restarted from a magnetometer fix
    HI_PRIOR = 1  # µT, hard iron assumed before the sphere fit knows it
    REACQ_WINDOW_S = 1  # s, shortest averaging window of a heading fix after a coast
    SETTLE_RATIO = 1  # settled once the orientation variance is back within this × before
    SETTLE_MAX_S = 1  # s, longest a segment is marked settling after its fix
    SETTLE_GRAVITY = 1  # flag: while settling after a fix, the inclination from gravity alone
    COAST_FOLLOW = 1  # flag: a coasting segment turns with the other one (elbow held)


N_PARAMS = total(Param)


class Calib(Blocks):
    """The calibration vector (from ``BodyCalibration``); per-sensor blocks upper then lower."""

    QGB = 4  # q_enu_gb
    S2S_U = 4  # sensor-to-segment rotations
    S2S_L = 4
    BIAS_U = 3  # gyro biases, rad/s, sensor axes
    BIAS_L = 3
    R_U = 3  # sensor offsets in their segment frames, m
    R_L = 3
    ELBOW = 3  # elbow in the upper-arm frame, m
    MAG_NORM = 2  # still-pose field norm (µT), U and L
    MAG_DIP = 2  # still-pose field dip (rad), U and L
    QGB_L = 4  # GB as the forearm sensor's magnetometer sees it (its hard iron turns it)
    STILL_F = 6  # still-pose mean specific force, m/s², sensor axes, U then L
    STILL_M = 6  # still-pose mean field, µT, sensor axes, U then L
    HAS_STILL = 1  # whether STILL_F / STILL_M are known
    GYRO_M = 18  # gyro scale / cross-axis matrices, row-major, U then L: ω = M (gyro − bias)
    GATE_NORM = 2  # field-norm gate (fraction) once the hard iron is known, U and L
    GATE_DIP = 2  # field-dip gate (rad) once the hard iron is known, U and L
    ACC_M = 18  # accelerometer matrices, row-major, U then L: f = A (acc − b)
    ACC_B = 6  # accelerometer offsets (m/s², sensor axes), U then L
    HARD_IRON = 6  # hard iron known before tracking (µT, sensor axes), U then L
    HAS_HARD_IRON = 2  # whether each is known (1.0) or left to the sphere fit (0.0)


N_CALIB = total(Calib)


class Aux(Blocks):
    """Auxiliary state carried from step to step; per-sensor blocks upper then lower."""

    PREV_W = 6  # previous segment-frame gyro rate (rad/s), for ω̇
    LP = 12  # low-pass last input and output (3 + 3) per segment
    INIT = 1  # 1.0 once initialised
    CONSTRAINT = 1  # last Y_U · Z_L before the constraint update
    ELBOW_ACC_LEFT = 1  # m/s², acceleration left in the forearm's reading this step (size)
    UNCOMPENSATED = 2  # this step's reading kept its segment's own acceleration (U, L)
    MAG_USED = 2  # whether each heading update used the magnetometer
    QGB = 8  # GB as each sensor's magnetometer sees it
    REF_NORM = 2  # field norm (µT) each sensor expects
    REF_DIP = 2  # field dip (rad) each sensor expects
    HARD_IRON = 6  # hard-iron estimate (µT, sensor axes)
    FIT_S = 32  # sphere-fit normal matrix, 4×4 per sensor
    FIT_G = 8  # sphere-fit right-hand side, 4 per sensor
    FIT_COUNT = 1  # steps since the last solve
    HI_VALID = 2  # whether each hard-iron estimate is valid
    PREV_OK = 2  # whether PREV_W is the previous sample's (midpoint rule, ω̇)
    SINCE_GYRO = 2  # s since each sensor's last valid gyro sample
    SINCE_COAST = 2  # s since each segment last coasted
    COAST_LEN = 2  # s each segment has been coasting (0 while it has data)
    HEADING_LOST = 2  # 1.0 after a coast longer than HOLD_S, until a magnetometer fix
    DT_NOMINAL = 1  # s, the last step that was not a gap
    # Re-acquisition after a coast, per segment: the samples since the first one after the
    # coast, seen in that sample's segment frame (fixed in GB), integrated over time.
    ACQ_DQ = 8  # rotation from that frame to the current segment frame (gyro-integrated)
    ACQ_F = 6  # ∫ specific force dt (m/s), in that frame
    ACQ_M = 6  # ∫ field dt (µT s), in that frame
    ACQ_V0 = 6  # the sensor's velocity from its segment's rotation at the start, m/s
    ACQ_VE0 = 3  # the elbow's velocity (m/s, GB) at the forearm's start; NaN: not known
    ACQ_T = 2  # s integrated (0: not started)
    # Settling after the fix: the orientation variance (trace of the segment's block of P)
    # of the last normal step, and the time since the fix (negative: not settling).
    SETTLE_REF = 2
    FIX_VAR = 2  # orientation variance (trace) right after the last heading fix, U and L
    TILT_T = 2  # s since the fix while the inclination comes from gravity alone (< 0: not)
    LOST_VAR = 2  # heading variance (quaternion units²) the last coast left, U and L
    # Recent rates about the elbow's two axes (mean products, rad²/s², forgetting over
    # RATE_STATS_TAU_S): upper·forearm and forearm² along Y_U, then the same along Z_L.
    RATE_STATS = 4
    SINCE_FIX = 2
    GATE_NORM = 2  # the calibration's field gates once the hard iron is known (0: none)
    GATE_DIP = 2
    FLAGS = 1  # the last step's STEP_* flags


N_AUX = total(Aux)


class Work(Blocks):
    """Scratch space after the auxiliary state (so a step allocates nothing)."""

    F_U = 16  # 4×4 transition block of each segment, row-major
    F_L = 16
    T = N_STATE * N_STATE  # F P
    COL = N_STATE  # a column of P
    JAC = N_STATE  # a Jacobian row
    PH = N_STATE  # P Hᵀ


#: Bits of ``aux[Aux.FLAGS]`` after a step (and of ``ekf_run``'s flags output).
STEP_COAST_U = 1  # upper sensor missing or bad: its segment coasted
STEP_COAST_L = 2  # forearm sensor missing or bad
STEP_REACQ_U = 4  # the upper segment coasted and has no magnetometer fix yet, or is settling
STEP_REACQ_L = 8
STEP_GAP = 16  # the step before this sample spanned a gap (both segments coasted)
STEP_NOT_INIT = 32  # no valid sample of both sensors yet: the state is the start pose

#: Length of the ``aux`` array the kernel needs: auxiliary state, then the work area.
N_AUX_TOTAL = N_AUX + total(Work)
