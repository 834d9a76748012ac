"""Compile the tracking kernels before they are needed.

The EKF is one numba kernel compiled on first use and cached on disk (``cache=True``). On a
fresh install the first compile takes seconds; done by the first live tracker, it would
freeze the live view right after the still pose. :func:`compile_tracking_kernels` runs the
streaming path, a recalibration and the batch path once on a few seconds of synthetic
still samples, so a caller can do it ahead (the app runs this module in a child process at
start-up, which fills the on-disk cache).
Later calls only load from the cache, or find the kernels already compiled.
"""

from __future__ import annotations

import time

import numpy as np

from threedarm_gui.core import arm_ekf
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.interp_rows import interp_columns
from threedarm_gui.core.pipeline import ArmTracker, TrackerConfig, process_session
from threedarm_gui.core.quaternion_rows import integrate_rows
from threedarm_gui.core.samples import LOWER, UPPER, ImuSample, SensorStream
from threedarm_gui.core.segment_lengths import DEFAULT_LOWER_LENGTH_M, DEFAULT_UPPER_LENGTH_M

_RATE_HZ = 100.0
_SECONDS = 3.0  # long enough for the tracker's rate estimate (2 s) and some tracking


def _still_samples() -> list[ImuSample]:
    """Both sensors hanging still in the aligned pose: +z up reads +g, a plausible field."""
    out = []
    for t in np.arange(0.0, _SECONDS, 1.0 / _RATE_HZ):
        for sensor in (UPPER, LOWER):
            out.append(
                ImuSample(float(t), sensor, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), (20.0, 0.0, -40.0))
            )
    return out


def compile_tracking_kernels() -> float:
    """Run the live and batch EKF paths once (compiling or loading them); returns seconds."""
    t0 = time.perf_counter()
    one = qt.IDENTITY
    calib = BodyCalibration(one, one, one, DEFAULT_UPPER_LENGTH_M, DEFAULT_LOWER_LENGTH_M)
    samples = _still_samples()
    for name in ("ekf", "ekf-unconstrained"):
        tracker = ArmTracker(TrackerConfig(filter=name, calibration=calib))
        for s in samples:
            tracker.push(s)
        tracker.update_calibration(calib)  # the mid-stream recalibration kernel
        tracker.flush()
    streams = {
        k: SensorStream.from_samples([s for s in samples if s.sensor == k]) for k in (UPPER, LOWER)
    }
    process_session(streams, TrackerConfig(calibration=calib))
    # A file's hard-iron seed (core.hard_iron_seed) runs the kernel's sphere fit alone.
    arm_ekf.first_hard_iron_solution(
        np.zeros(2), np.zeros((2, 3)), arm_ekf.calibration_vector(calib),
        ArmEkfParams().vector(_RATE_HZ), 0, 50,
    )  # fmt: skip
    # A long session's kinematics go through the compiled quaternion loops (short ones not).
    many = np.tile(qt.IDENTITY, (qt.ROWS_COMPILED, 1))
    qt.rotate(qt.multiply(many, many), [0.0, 0.0, -1.0])
    # A file's refinement and swing calibration integrate the gyros in a compiled loop.
    integrate_rows(np.tile(qt.IDENTITY, (2, 1)), np.empty((3, 4)))
    # ... and its pairing through the compiled interpolation (the types the pairing passes).
    xp = np.arange(3.0)
    x = np.array([0.5, 1.5])
    interp_columns(
        x, xp, np.searchsorted(xp, x), np.zeros((3, 3)), np.arange(3), np.empty((2, 3))
    )  # fmt: skip
    return time.perf_counter() - t0


if __name__ == "__main__":  # ``python -m threedarm_gui.core.warmup``: fill the cache, say how long
    print(f"tracking kernels ready after {compile_tracking_kernels():.1f} s")
