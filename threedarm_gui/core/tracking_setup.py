"""What a file's tracking runs before the EKF, in one place (``threedarm process``, replay,
the benchmarks): the aligned mode's refinement from the elbow, the gyro self-calibration
from the magnetometer, then each magnetometer's hard iron from the first minutes."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

from threedarm_gui.core.aligned_refinement import AlignedHeadingReport, refined_config
from threedarm_gui.core.gyro_self_calibration import (
    GyroSelfCalibrationReport,
    gyro_corrected_config,
)
from threedarm_gui.core.hard_iron_seed import hard_iron_seeded_config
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
    """``config`` refined (:func:`refined_config`), gyro-corrected
    (:func:`gyro_corrected_config`) and with the hard irons known from the start
    (:func:`hard_iron_seeded_config`) from ``streams``; ``imu_calibrated``: the sensors whose
    samples an IMU calibration corrected (their gyros are not self-calibrated);
    ``self_calibrate`` False: no gyro self-calibration at all. (The accelerometers'
    self-calibration, :func:`~threedarm_gui.core.accel_self_calibration.accel_corrected_streams`,
    comes before: it changes the readings the refinement and the still pose see.)"""
    cfg, heading = refined_config(streams, config)
    gyro = None
    if self_calibrate:
        cfg, gyro = gyro_corrected_config(streams, cfg, imu_calibrated)
    cfg = hard_iron_seeded_config(streams, cfg)
    return TrackingSetup(cfg, heading, gyro)
