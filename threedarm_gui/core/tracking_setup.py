"""What a file's tracking runs before the EKF, in one place (``threedarm process``, replay,
the benchmarks): the aligned mode's refinement from the elbow, the gyro self-calibration
from the magnetometer (then, when it corrected a gyro, the refinement again on the
corrected gyros, and a swing calibration's lengths again from the corrected gyros), then
each magnetometer's hard iron from the first minutes."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

from threedarm_gui.core.aligned_refinement import AlignedHeadingReport, refined_config
from threedarm_gui.core.body_calibration import BodyCalibration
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
    swing_lengths: dict[str, Any] | None = None


#: A swing calibration run again on other readings of the same session: the calibration,
#: or why it was refused.
SwingRerun = Callable[[dict[str, SensorStream]], "BodyCalibration | str"]


def tracking_setup(
    streams: dict[str, SensorStream],
    config: TrackerConfig,
    imu_calibrated: Collection[str] = (),
    self_calibrate: bool = True,
    swing_again: SwingRerun | None = None,
) -> TrackingSetup:
    """``config`` refined (:func:`refined_config`), gyro-corrected
    (:func:`gyro_corrected_config`) and with the hard irons known from the start
    (:func:`hard_iron_seeded_config`) from ``streams``; ``imu_calibrated``: the sensors whose
    samples an IMU calibration corrected (their gyros are not self-calibrated);
    ``self_calibrate`` False: no gyro self-calibration at all. ``swing_again``: for a
    ``config`` whose calibration came from a swing, that swing calibration as it was run
    (same options), to run again on the corrected gyros (:func:`swing_lengths_again`).
    (The accelerometers' self-calibration,
    :func:`~threedarm_gui.core.accel_self_calibration.accel_corrected_streams`, comes
    before: it changes the readings the refinement and the still pose see.)"""
    cfg, heading = refined_config(streams, config)
    gyro = None
    lengths = None
    if self_calibrate:
        cfg, gyro = gyro_corrected_config(streams, cfg, imu_calibrated)
        if gyro is not None and gyro.applied:
            if heading is not None:
                cfg, heading = refined_again(streams, config, cfg)
            if swing_again is not None:
                cfg, lengths = swing_lengths_again(streams, cfg, swing_again)
    cfg = hard_iron_seeded_config(streams, cfg)
    return TrackingSetup(cfg, heading, gyro, lengths)


def _turned(streams: dict[str, SensorStream], cal: BodyCalibration) -> dict[str, SensorStream]:
    """The readings with each gyro turned and scaled by its matrix (``M g``)."""
    return {n: s.gyro_turned(cal.gyro_matrix(n)) for n, s in streams.items()}


#: What a swing calibration on the corrected gyros replaces: the lever arms and lengths.
LEVER_FIELDS = (
    "upper_length_m",
    "lower_length_m",
    "upper_sensor_offset_m",
    "lower_sensor_offset_m",
)


def swing_rerun(**options: Any) -> SwingRerun:
    """:func:`~threedarm_gui.core.swing_calibration.calibrate_swing` with ``options`` (the
    first run's), as a :data:`SwingRerun`: its calibration, or why it was refused."""
    from threedarm_gui.core.swing_calibration import calibrate_swing

    def run(streams: dict[str, SensorStream]) -> BodyCalibration | str:
        again = calibrate_swing(streams, **options)
        if again.ok and again.calibration is not None:
            return again.calibration
        return again.reason or "the swing calibration was refused"

    return run


def swing_lengths_again(
    streams: dict[str, SensorStream], corrected: TrackerConfig, swing: SwingRerun
) -> tuple[TrackerConfig, dict[str, Any]]:
    """``corrected`` (a swing calibration, then gyro-corrected) with the lengths that
    :func:`lever_arms_again` finds, and its report."""
    cal = corrected.calibration
    assert cal is not None  # a gyro fit ran, so there was a calibration
    new, report = lever_arms_again(streams, cal, swing)
    out = dataclasses.replace(
        corrected,
        calibration=new,
        upper_length_m=new.upper_length_m,
        lower_length_m=new.lower_length_m,
    )
    return out, report


def lever_arms_again(
    streams: dict[str, SensorStream], calibration: BodyCalibration, swing: SwingRerun
) -> tuple[BodyCalibration, dict[str, Any]]:
    """``calibration`` (a swing's, with the gyro matrices a self-calibration found) with the
    segment lengths and the sensors' offsets from the joints that ``swing`` finds on
    ``streams`` (the swing's recording, or a whole session starting with it) with each gyro
    turned by its matrix; and a report (JSON-ready) of the lengths before and after. When
    ``swing`` refuses the corrected readings, ``calibration`` is returned as it is.

    Why: the lever arms come from the swing's centripetal acceleration, ``|ω|² r``, so a
    gyro scale error ``s`` makes them ``(1 + s)⁻²`` long: the 3 % an MPU-9250 may have is
    about 2 cm on a 30 cm segment. Only the lever arms are taken: the rotations stay those
    of the raw readings' fit (the gyro matrix of the field fit is in the magnetometer's
    axes, not the accelerometer's: on the diagnosis seeds, taking the second fit's
    mountings too made some sessions' elbow worse while the lengths improved)."""
    before = {k: float(getattr(calibration, k)) for k in LEVER_FIELDS[:2]}
    again = swing(_turned(streams, calibration))
    if isinstance(again, str):
        return calibration, {"applied": False, "reason": again, **before}
    new = {k: getattr(again, k) for k in LEVER_FIELDS}
    after = {f"{k}_corrected_gyros": float(new[k]) for k in LEVER_FIELDS[:2]}
    return dataclasses.replace(calibration, **new), {"applied": True, **before, **after}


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
    cfg, heading = refined_config(_turned(streams, cal), config)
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
