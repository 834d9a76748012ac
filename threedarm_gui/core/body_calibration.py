"""The sensor-to-body calibration: everything the tracker needs to map sensors to the arm.

Produced by the still-pose alignment (``method="aligned"``, thesis 3.4) or by the swing
calibration (``method="swing"``, thesis chapter 4), stored in the session sidecar and in
``OUT.json`` of ``threedarm process`` (contract keys ``upper_length_m``, ``lower_length_m``,
``upper_sensor_to_segment``, ``lower_sensor_to_segment``), and reapplied to later recordings.

Frames: ``q_enu_gb`` is the GB frame relative to (magnetic) ENU; ``*_sensor_to_segment``
take sensor-frame vectors to segment-frame vectors (so the segment orientation in GB is
``q_GB_seg = q_enu_gb* ⊗ q_ENU_sensor ⊗ sensor_to_segment*``). Sensor offsets are the
sensor's position in its segment frame relative to the segment's proximal joint (shoulder
for the upper arm, elbow for the forearm), in metres; by default each sensor sits at the
distal end, ``(0, 0, −length)``.

Gyroscopes: ``gyro_matrix_upper`` / ``gyro_matrix_lower`` (3, 3) correct each sensor's
scale and cross-axis errors, ``ω = M (gyro − bias)`` in sensor axes (rad/s); None is the
identity. They come from the session's own magnetometer
(:mod:`threedarm_gui.core.gyro_self_calibration`) and are a property of the sensor, not of
the mounting.

Accelerometers: ``accel_matrix_*`` (3, 3) and ``accel_bias_*_m_s2`` (3,) correct each
sensor's readings, ``f = A (acc − b)`` in sensor axes (m/s²); None is no correction. The live
app finds them from the arm's motion after the calibration
(:mod:`threedarm_gui.core.accel_self_calibration`) and turns the still-pose quantities to
the corrected readings (:func:`~threedarm_gui.core.accel_self_calibration.
accel_corrected_calibration`); the tracker then applies them to every raw reading. A file's
tracking corrects its readings before calibrating instead, and leaves these None.

Magnetometers: ``hard_iron_upper_uT`` / ``hard_iron_lower_uT`` (3,) are each sensor's hard
iron (µT, sensor axes) as a file's first minutes give it
(:mod:`threedarm_gui.core.hard_iron_seed`); the tracker removes it from the field from
the first sample on, until its own sphere fit has a solution. None: not known before
tracking (live, where the future is not there yet).

Clocks: ``lower_time_offset_s`` is how much later the forearm sensor stamps the same
instant than the upper sensor (forearm stamp − upper stamp, s; each BLE link adds its own
latency). The tracker subtracts it from the forearm's time stamps before pairing, so its
output stays on the upper sensor's time line (:mod:`threedarm_gui.core.sensor_clock`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qt

Array = NDArray[np.float64]

SIDES = ("right", "left")
_STILL_KEYS = (
    "still_force_upper_m_s2",
    "still_field_upper_uT",
    "still_force_lower_m_s2",
    "still_field_lower_uT",
)
_GYRO_KEYS = ("gyro_matrix_upper", "gyro_matrix_lower")
_ACCEL_MATRIX_KEYS = ("accel_matrix_upper", "accel_matrix_lower")
_ACCEL_BIAS_KEYS = ("accel_bias_upper_m_s2", "accel_bias_lower_m_s2")
_HARD_IRON_KEYS = ("hard_iron_upper_uT", "hard_iron_lower_uT")


def _vec(values: Any, n: int, name: str) -> Array:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"calibration field {name} needs {n} finite numbers, got {values!r}")
    return a


def _matrix(values: Any, name: str) -> Array | None:
    """A 3 × 3 matrix from its rows (None stays None)."""
    return None if values is None else _vec(values, 9, name).reshape(3, 3)


@dataclass(frozen=True)
class BodyCalibration:
    """Sensor-to-segment rotations, GB frame, lengths and gyro biases (see module doc)."""

    q_enu_gb: Array
    upper_sensor_to_segment: Array
    lower_sensor_to_segment: Array
    upper_length_m: float
    lower_length_m: float
    side: str = "right"
    gyro_bias_upper_rad_s: Array = field(default_factory=lambda: np.zeros(3))
    gyro_bias_lower_rad_s: Array = field(default_factory=lambda: np.zeros(3))
    method: str = "aligned"
    upper_sensor_offset_m: Array | None = None
    lower_sensor_offset_m: Array | None = None
    #: Field magnitude (µT) and dip (rad, positive downwards) each sensor saw when still;
    #: NaN when unknown (the magnetometer is then never gated).
    mag_norm_upper_uT: float = float("nan")
    mag_norm_lower_uT: float = float("nan")
    mag_dip_upper_rad: float = float("nan")
    mag_dip_lower_rad: float = float("nan")
    #: Spread (standard deviation) of each sensor's field norm (µT) and dip (rad) while
    #: still: the sensor's own noise, which sets how tightly the tracker gates its field
    #: once the hard iron is known; NaN when unknown (the fixed gates are used).
    mag_norm_std_upper_uT: float = float("nan")
    mag_norm_std_lower_uT: float = float("nan")
    mag_dip_std_upper_rad: float = float("nan")
    mag_dip_std_lower_rad: float = float("nan")
    #: How much further east (rad, about ENU z) the forearm sensor's magnetometer puts GB
    #: than the upper sensor's: their hard iron differs, so each sees its own north.
    lower_heading_offset_rad: float = 0.0
    #: Mean specific force (m/s²) and field (µT) of each sensor in the still pose, sensor
    #: axes: lets the tracker re-derive its magnetic references once it knows the hard iron.
    still_force_upper_m_s2: Array | None = None
    still_field_upper_uT: Array | None = None
    still_force_lower_m_s2: Array | None = None
    still_field_lower_uT: Array | None = None
    #: Forearm time stamp − upper time stamp of the same instant, s (see module doc).
    lower_time_offset_s: float = 0.0
    #: Gyro scale and cross-axis corrections (3, 3), ``ω = M (gyro − bias)``; None: identity.
    gyro_matrix_upper: Array | None = None
    gyro_matrix_lower: Array | None = None
    #: Accelerometer corrections, ``f = A (acc − b)`` (see module doc); None: none.
    accel_matrix_upper: Array | None = None
    accel_matrix_lower: Array | None = None
    accel_bias_upper_m_s2: Array | None = None
    accel_bias_lower_m_s2: Array | None = None
    #: Hard iron (µT, sensor axes) known before tracking (see module doc); None: unknown.
    hard_iron_upper_uT: Array | None = None
    hard_iron_lower_uT: Array | None = None

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"side must be one of {SIDES}, got {self.side!r}")
        for name in ("upper_length_m", "lower_length_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be a positive length in metres, got {v!r}")
        for name in _GYRO_KEYS + _ACCEL_MATRIX_KEYS:
            m = getattr(self, name)
            if m is not None and (np.shape(m) != (3, 3) or not np.all(np.isfinite(m))):
                raise ValueError(f"{name} must be a finite 3 × 3 matrix, got {m!r}")
        for name in _ACCEL_BIAS_KEYS + _HARD_IRON_KEYS:
            b = getattr(self, name)
            if b is not None and (np.shape(b) != (3,) or not np.all(np.isfinite(b))):
                raise ValueError(f"{name} must be 3 finite numbers, got {b!r}")
        if not math.isfinite(float(self.lower_time_offset_s)):
            raise ValueError(
                f"lower_time_offset_s must be finite, got {self.lower_time_offset_s!r}"
            )

    def gyro_matrix(self, sensor: str) -> Array:
        """The gyro correction (3, 3) of ``sensor`` (``upper`` or ``lower``), identity if none."""
        m = getattr(self, f"gyro_matrix_{sensor}")
        return np.eye(3) if m is None else np.asarray(m, dtype=np.float64)

    def accel_matrix(self, sensor: str) -> Array:
        """The accelerometer's matrix (3, 3) of ``sensor``, identity if none."""
        m = getattr(self, f"accel_matrix_{sensor}")
        return np.eye(3) if m is None else np.asarray(m, dtype=np.float64)

    def accel_bias(self, sensor: str) -> Array:
        """The accelerometer's offset (3,) m/s² of ``sensor``, zeros if none."""
        b = getattr(self, f"accel_bias_{sensor}_m_s2")
        return np.zeros(3) if b is None else np.asarray(b, dtype=np.float64)

    def hard_iron(self, sensor: str) -> Array | None:
        """``sensor``'s hard iron (3,) µT known before tracking, or None."""
        h = getattr(self, f"hard_iron_{sensor}_uT")
        return None if h is None else np.asarray(h, dtype=np.float64)

    def accel_corrected(self, sensor: str) -> bool:
        """Whether the calibration corrects ``sensor``'s accelerometer."""
        return getattr(self, f"accel_matrix_{sensor}") is not None

    @property
    def upper_offset(self) -> Array:
        """Upper sensor position in the upper-arm frame relative to the shoulder, m (3,)."""
        if self.upper_sensor_offset_m is not None:
            return np.asarray(self.upper_sensor_offset_m, dtype=np.float64)
        return np.array([0.0, 0.0, -self.upper_length_m])

    @property
    def lower_offset(self) -> Array:
        """Lower sensor position in the forearm frame relative to the elbow, m (3,)."""
        if self.lower_sensor_offset_m is not None:
            return np.asarray(self.lower_sensor_offset_m, dtype=np.float64)
        return np.array([0.0, 0.0, -self.lower_length_m])

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict; quaternions as ``[w, x, y, z]``, lists of floats."""
        d: dict[str, Any] = {
            "method": self.method,
            "side": self.side,
            "upper_length_m": float(self.upper_length_m),
            "lower_length_m": float(self.lower_length_m),
            "upper_sensor_to_segment": [float(v) for v in self.upper_sensor_to_segment],
            "lower_sensor_to_segment": [float(v) for v in self.lower_sensor_to_segment],
            "q_enu_gb": [float(v) for v in self.q_enu_gb],
            "gyro_bias_upper_rad_s": [float(v) for v in self.gyro_bias_upper_rad_s],
            "gyro_bias_lower_rad_s": [float(v) for v in self.gyro_bias_lower_rad_s],
            "upper_sensor_offset_m": [float(v) for v in self.upper_offset],
            "lower_sensor_offset_m": [float(v) for v in self.lower_offset],
            "lower_heading_offset_deg": math.degrees(self.lower_heading_offset_rad),
            "lower_time_offset_s": float(self.lower_time_offset_s),
        }
        for key in _STILL_KEYS:
            val = getattr(self, key)
            if val is not None:
                d[key] = [float(v) for v in val]
        for key in _GYRO_KEYS + _ACCEL_MATRIX_KEYS:  # rows of the matrix
            val = getattr(self, key)
            if val is not None:
                d[key] = [[float(v) for v in row] for row in np.asarray(val)]
        for key in _ACCEL_BIAS_KEYS + _HARD_IRON_KEYS:
            val = getattr(self, key)
            if val is not None:
                d[key] = [float(v) for v in val]
        for sensor in ("upper", "lower"):
            norm = float(getattr(self, f"mag_norm_{sensor}_uT"))
            if math.isfinite(norm):
                d[f"mag_norm_{sensor}_uT"] = norm
                d[f"mag_dip_{sensor}_deg"] = math.degrees(getattr(self, f"mag_dip_{sensor}_rad"))
            norm_std = float(getattr(self, f"mag_norm_std_{sensor}_uT"))
            dip_std = float(getattr(self, f"mag_dip_std_{sensor}_rad"))
            if math.isfinite(norm_std) and math.isfinite(dip_std):
                d[f"mag_norm_std_{sensor}_uT"] = norm_std
                d[f"mag_dip_std_{sensor}_deg"] = math.degrees(dip_std)
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> BodyCalibration:
        """Inverse of :meth:`to_json`; ``ValueError`` naming the bad or missing field."""
        try:
            up_off = d.get("upper_sensor_offset_m")
            lo_off = d.get("lower_sensor_offset_m")
            return BodyCalibration(
                q_enu_gb=qt.normalize(_vec(d.get("q_enu_gb", qt.IDENTITY), 4, "q_enu_gb")),
                upper_sensor_to_segment=qt.normalize(
                    _vec(d["upper_sensor_to_segment"], 4, "upper_sensor_to_segment")
                ),
                lower_sensor_to_segment=qt.normalize(
                    _vec(d["lower_sensor_to_segment"], 4, "lower_sensor_to_segment")
                ),
                upper_length_m=float(d["upper_length_m"]),
                lower_length_m=float(d["lower_length_m"]),
                side=str(d.get("side", "right")),
                gyro_bias_upper_rad_s=_vec(d.get("gyro_bias_upper_rad_s", [0, 0, 0]), 3, "bias"),
                gyro_bias_lower_rad_s=_vec(d.get("gyro_bias_lower_rad_s", [0, 0, 0]), 3, "bias"),
                method=str(d.get("method", "aligned")),
                upper_sensor_offset_m=None if up_off is None else _vec(up_off, 3, "offset"),
                lower_sensor_offset_m=None if lo_off is None else _vec(lo_off, 3, "offset"),
                mag_norm_upper_uT=float(d.get("mag_norm_upper_uT", math.nan)),
                mag_norm_lower_uT=float(d.get("mag_norm_lower_uT", math.nan)),
                mag_dip_upper_rad=math.radians(float(d.get("mag_dip_upper_deg", math.nan))),
                mag_dip_lower_rad=math.radians(float(d.get("mag_dip_lower_deg", math.nan))),
                mag_norm_std_upper_uT=float(d.get("mag_norm_std_upper_uT", math.nan)),
                mag_norm_std_lower_uT=float(d.get("mag_norm_std_lower_uT", math.nan)),
                mag_dip_std_upper_rad=math.radians(float(d.get("mag_dip_std_upper_deg", math.nan))),
                mag_dip_std_lower_rad=math.radians(float(d.get("mag_dip_std_lower_deg", math.nan))),
                lower_heading_offset_rad=math.radians(
                    float(d.get("lower_heading_offset_deg", 0.0))
                ),
                # Absent in calibrations saved before the clock offset was kept: none.
                lower_time_offset_s=float(d.get("lower_time_offset_s", 0.0)),
                **{k: None if d.get(k) is None else _vec(d[k], 3, k) for k in _STILL_KEYS},
                **{k: _matrix(d.get(k), k) for k in _GYRO_KEYS + _ACCEL_MATRIX_KEYS},
                **{
                    k: None if d.get(k) is None else _vec(d[k], 3, k)
                    for k in _ACCEL_BIAS_KEYS + _HARD_IRON_KEYS
                },
            )
        except KeyError as exc:
            raise ValueError(f"calibration is missing the field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"calibration is not valid: {exc}") from None
