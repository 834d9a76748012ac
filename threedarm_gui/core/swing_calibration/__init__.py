"""Sensor-to-body calibration from a still pose and one arm swing (thesis chapter 4, redone).

``calibrate_swing(streams, upper_length_m=None, lower_length_m=None, side="right")`` returns a
:class:`SwingCalibrationResult` with ``.calibration`` (a ``BodyCalibration`` or ``None``),
``.report`` (the quality checks) and ``.phases``. :class:`SwingPhaseTracker` follows the
movement live for the GUI wizard. Modules: ``signals`` (common grid, smoothing), ``phases``
(phase detection, batch and live), ``estimate`` (the equations), ``quality`` (checks),
``calibrate`` (the library call).
"""

from threedarm_gui.core.swing_calibration.calibrate import (
    SensorEstimate,
    SwingCalibrationResult,
    calibrate_swing,
)
from threedarm_gui.core.swing_calibration.phases import (
    PhaseParams,
    PhaseStatus,
    SwingPhases,
    SwingPhaseTracker,
    detect_phases,
)
from threedarm_gui.core.swing_calibration.quality import QualityCheck, QualityLimits, QualityReport
from threedarm_gui.core.swing_calibration.signals import CalibrationError

__all__ = [
    "CalibrationError",
    "PhaseParams",
    "PhaseStatus",
    "QualityCheck",
    "QualityLimits",
    "QualityReport",
    "SensorEstimate",
    "SwingCalibrationResult",
    "SwingPhaseTracker",
    "SwingPhases",
    "calibrate_swing",
    "detect_phases",
]
