"""What a file's tracking runs before the EKF, in one place (``threedarm process``, replay,
the benchmarks): the aligned mode's refinement from the elbow, the gyro self-calibration
from the magnetometer (then, when it corrected a gyro, the refinement again on the
corrected gyros), then each magnetometer's hard iron from the first minutes."""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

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
        if heading is not None and gyro is not None and gyro.applied:
            cfg, heading = refined_again(streams, config, cfg)
    cfg = hard_iron_seeded_config(streams, cfg)
    return TrackingSetup(cfg, heading, gyro)


def refined_again(
    streams: dict[str, SensorStream], config: TrackerConfig, corrected: TrackerConfig
) -> tuple[TrackerConfig, AlignedHeadingReport | None]:
    """The aligned refinement run again on the gyros the self-calibration corrected
    (``corrected``: ``config`` refined once, then gyro-corrected), with that calibration's
    gyro matrices and biases kept. The hinge fit integrates both gyros over a minute: a
    scale error of a few % turned its strap and clock estimates (on realistic sessions with
    both, refused or biased fits left the pronation 5-7° RMS off, 1.8° after this). The
    gyro fits themselves need only the first refinement's clock offset."""
    cal = corrected.calibration
    assert cal is not None  # a gyro fit ran, so there was a calibration
    turned = {
        n: SensorStream(s.t, s.acc, np.asarray(s.gyr) @ cal.gyro_matrix(n).T, s.mag, s.extra)
        for n, s in streams.items()
    }
    cfg, heading = refined_config(turned, config)
    if cfg.calibration is None:
        return corrected, heading
    # ω = M (g − b): the still pose of the turned readings found M b, the tracker reads g.
    keep = {k: getattr(cal, k) for k in _GYRO_FIELDS}
    return dataclasses.replace(
        cfg, calibration=dataclasses.replace(cfg.calibration, **keep)
    ), heading


_GYRO_FIELDS = (
    "gyro_bias_upper_rad_s",
    "gyro_bias_lower_rad_s",
    "gyro_matrix_upper",
    "gyro_matrix_lower",
)
