"""What a file's tracking runs before the EKF, in one place (``threedarm process``, replay,
the benchmarks): the aligned mode's refinement from the elbow, then the gyro
self-calibration from the magnetometer."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

from threedarm_gui.core.aligned_refinement import AlignedHeadingReport, refined_config
from threedarm_gui.core.gyro_self_calibration import (
    GyroSelfCalibrationReport,
    gyro_corrected_config,
)
from threedarm_gui.core.pipeline import TrackerConfig
from threedarm_gui.core.samples import SensorStream


@dataclass
class TrackingSetup:
    """The config to track with and the reports of the steps that made it (None: the step
    did not run)."""

    config: TrackerConfig
    heading: AlignedHeadingReport | None
    gyro: GyroSelfCalibrationReport | None


def tracking_setup(
    streams: dict[str, SensorStream],
    config: TrackerConfig,
    imu_calibrated: Collection[str] = (),
    self_calibrate: bool = True,
) -> TrackingSetup:
    """``config`` refined (:func:`refined_config`) and gyro-corrected
    (:func:`gyro_corrected_config`) from ``streams``; ``imu_calibrated``: the sensors whose
    samples an IMU calibration corrected (their gyros are not self-calibrated);
    ``self_calibrate`` False: no gyro self-calibration at all. (The accelerometers'
    self-calibration, :func:`~threedarm_gui.core.accel_self_calibration.accel_corrected_streams`,
    comes before: it changes the readings the refinement and the still pose see.)"""
    cfg, heading = refined_config(streams, config)
    gyro = None
    if self_calibrate:
        cfg, gyro = gyro_corrected_config(streams, cfg, imu_calibrated)
    return TrackingSetup(cfg, heading, gyro)
