"""Still-pose alignment (thesis 3.4), corrected: the GB frame and gyro biases from the
first seconds of a recording with the arm hanging still and the sensors aligned with GB.

The mean orientation uses Markley's eigenvector average (the thesis's plain mean of
quaternions fails when signs flip). The still pose is checked: a recording that does not
start still is refused with a reason, never silently used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.screening import bad_samples
from threedarm_gui.core.triad import triad_quaternion

Array = NDArray[np.float64]

#: Limits for "still": gyro RMS about its mean (rad/s) and accelerometer norm spread (m/s²).
STILL_GYRO_STD_RAD_S = 0.05
STILL_ACC_STD_M_S2 = 0.3
MIN_STILL_S = 2.0


class StillPoseError(ValueError):
    """The recording does not start with a usable still pose (reason in the message)."""


@dataclass(frozen=True)
class StillPoseStats:
    """Per-sensor statistics of the still pose (all in sensor axes)."""

    q_enu_sensor: Array  # (4,) Markley mean of TRIAD
    acc_mean_m_s2: Array  # (3,)
    mag_mean_uT: Array  # (3,)
    gyro_bias_rad_s: Array  # (3,)
    gyro_std_rad_s: float
    acc_norm_std_m_s2: float
    mag_norm_uT: float
    mag_dip_rad: float
    n: int
    mag_norm_std_uT: float = float("nan")  # spread of |m| and of the dip: the sensor's noise
    mag_dip_std_rad: float = float("nan")


def still_stats(stream: SensorStream, t0: float, t1: float, name: str) -> StillPoseStats:
    """Statistics of ``stream``'s good samples (``core.screening``) over ``[t0, t1)`` s;
    ``StillPoseError`` if not still."""
    sel = (stream.t >= t0) & (stream.t < t1)
    win = np.flatnonzero(sel)  # screened in the window only: a session can be hours long
    sel[win] = ~bad_samples(stream.acc[win], stream.gyr[win], stream.mag[win])
    n = int(np.count_nonzero(sel))
    span = float(stream.t[sel][-1] - stream.t[sel][0]) if n > 1 else 0.0
    if span < MIN_STILL_S:
        raise StillPoseError(
            f"no still pose: the {name} sensor has only {span:.1f} s of data in the first "
            f"{t1 - t0:.0f} s (at least {MIN_STILL_S:.0f} s needed)"
        )
    acc, gyr, mag = stream.acc[sel], stream.gyr[sel], stream.mag[sel]
    g_std = float(np.sqrt(np.mean(np.sum((gyr - gyr.mean(axis=0)) ** 2, axis=1))))
    a_std = float(np.std(np.linalg.norm(acc, axis=1)))
    if g_std > STILL_GYRO_STD_RAD_S or a_std > STILL_ACC_STD_M_S2:
        # Name the reading that moved: the gyro (turning) or the accelerometer (shaking).
        if g_std > STILL_GYRO_STD_RAD_S:
            what = (
                f"gyro spread {math.degrees(g_std):.1f} °/s, limit "
                f"{math.degrees(STILL_GYRO_STD_RAD_S):.1f} °/s"
            )
        else:
            what = f"acceleration spread {a_std:.2f} m/s², limit {STILL_ACC_STD_M_S2:.2f} m/s²"
        raise StillPoseError(
            f"no still pose: the {name} sensor moved during the first {t1 - t0:.0f} s "
            f"({what}); start with the arm hanging still"
        )
    q = qt.average(triad_quaternion(acc, mag))
    m_mean = mag.mean(axis=0)
    up = acc.mean(axis=0) / np.linalg.norm(acc.mean(axis=0))
    norms = np.linalg.norm(mag, axis=1)
    mnorm = float(np.mean(norms))
    dip = float(math.asin(float(np.clip(-(m_mean @ up) / np.linalg.norm(m_mean), -1.0, 1.0))))
    # Per-sample dip (field against the sample's own up): both are invariant to a small sway,
    # so their spread is the magnetometer's (and accelerometer's) noise.
    ups = acc / np.linalg.norm(acc, axis=1, keepdims=True)
    dips = np.arcsin(np.clip(-np.einsum("ni,ni->n", mag, ups) / norms, -1.0, 1.0))
    return StillPoseStats(
        q, acc.mean(axis=0), m_mean, gyr.mean(axis=0), g_std, a_std, mnorm, dip, n,
        float(np.std(norms)), float(np.std(dips)),
    )  # fmt: skip


def heading_and_tilt(q_enu_sensor: Array) -> tuple[float, Array]:
    """Split ``q_ENU_sensor = Rz(heading) ⊗ q_tilt``: heading (rad about up) and the tilt
    quaternion that levels the sensor frame (the shortest arc taking its up axis to z)."""
    up_s = qt.rotate(qt.conjugate(q_enu_sensor), [0.0, 0.0, 1.0])
    axis = np.cross(up_s, [0.0, 0.0, 1.0])
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(up_s[2]))
    q_tilt = qt.IDENTITY.copy() if s < 1e-12 else qt.from_axis_angle(axis, angle)
    q_z = qt.multiply(q_enu_sensor, qt.conjugate(q_tilt))
    heading = 2.0 * math.atan2(float(q_z[3]), float(q_z[0]))
    return heading, q_tilt


def align_from_still_pose(
    streams: dict[str, SensorStream],
    *,
    upper_length_m: float,
    lower_length_m: float,
    side: str = "right",
    still_s: float = 10.0,
) -> BodyCalibration:
    """Aligned mounting (thesis ch. 3): GB is the upper sensor's frame in the still pose;
    each sensor's still-pose orientation becomes its sensor-to-segment rotation."""
    for name in (UPPER, LOWER):
        if name not in streams or len(streams[name]) == 0:
            raise StillPoseError(f"the session has no samples of the {name} sensor")
    t0 = min(float(streams[UPPER].t[0]), float(streams[LOWER].t[0]))
    su = still_stats(streams[UPPER], t0, t0 + still_s, UPPER)
    sl = still_stats(streams[LOWER], t0, t0 + still_s, LOWER)
    # GB: z up (gravity), x the upper sensor's x made horizontal. Each sensor's tilt is its
    # sensor-to-segment rotation; the heading of the aligned sensors is shared, and the
    # difference of their magnetic headings is the forearm sensor's hard-iron offset (the
    # thesis's per-sensor mean turned it into a wrong mounting of up to ~20°).
    head_u, tilt_u = heading_and_tilt(su.q_enu_sensor)
    head_l, tilt_l = heading_and_tilt(sl.q_enu_sensor)
    q_enu_gb = qt.from_axis_angle([0.0, 0.0, 1.0], head_u)
    s2s_u, s2s_l = tilt_u, tilt_l
    offset = math.remainder(head_l - head_u, 2 * math.pi)
    return BodyCalibration(
        q_enu_gb=q_enu_gb,
        upper_sensor_to_segment=s2s_u,
        lower_sensor_to_segment=s2s_l,
        upper_length_m=upper_length_m,
        lower_length_m=lower_length_m,
        side=side,
        gyro_bias_upper_rad_s=su.gyro_bias_rad_s,
        gyro_bias_lower_rad_s=sl.gyro_bias_rad_s,
        method="aligned",
        mag_norm_upper_uT=su.mag_norm_uT,
        mag_norm_lower_uT=sl.mag_norm_uT,
        mag_dip_upper_rad=su.mag_dip_rad,
        mag_dip_lower_rad=sl.mag_dip_rad,
        mag_norm_std_upper_uT=su.mag_norm_std_uT,
        mag_norm_std_lower_uT=sl.mag_norm_std_uT,
        mag_dip_std_upper_rad=su.mag_dip_std_rad,
        mag_dip_std_lower_rad=sl.mag_dip_std_rad,
        lower_heading_offset_rad=offset,
        still_force_upper_m_s2=su.acc_mean_m_s2,
        still_field_upper_uT=su.mag_mean_uT,
        still_force_lower_m_s2=sl.acc_mean_m_s2,
        still_field_lower_uT=sl.mag_mean_uT,
    )
