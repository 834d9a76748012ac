"""Each sensor's hard iron from a file's first minutes, known to the tracker from its start.

The EKF fits each magnetometer's hard iron while it tracks (a sphere fit, ``core.arm_ekf``)
and until the field has been seen from enough directions it does not know it. Live that is
all there is. A file has its future: the same sphere fit, run over the sensor's own samples
before tracking, gives the estimate the tracker would reach a little later, and the hard
iron is a property of the sensor, so it holds from the session's first sample. Without it
a segment whose sensor drops out early (an outage in the calibration or the first seconds of
movement is common over BLE) restarts its heading with the hard iron unknown: the averaged
field fails its norm gate, only the inclination is restarted, and the heading stays off by
tens of degrees for tens of seconds.

The tracker removes the seed from the field and derives its magnetic references with it
from the first sample, so such a restart finds a field that passes its gates. It does not
take the seed for its own fit's solution: until the sphere fit has one, the heading updates
keep the noise of an unknown hard iron and the fixed field gates. Near a magnetised object
the seed is a sphere fitted to a field that is not one, and trusting it fully from the start
cost accuracy there (held-out simulated sessions, dipole condition: aligned wrist 0.66 →
0.75 cm; with the seed used as it is now 0.67 cm).

The fit is the tracker's own compiled one (``|m|² = 2 m·h + c``, linear in ``h`` and ``c``,
the normal equations decaying with ``hard_iron_tau_s``), solved every ``SOLVE_EVERY`` valid
samples until its first solution that passes its own tests (field spread about its mean at
least ``hard_iron_min_spread`` × |B| on every axis; sphere radius near the still pose's
|B|), within the first ``WINDOW_S``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import arm_ekf
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.screening import bad_samples

Array = NDArray[np.float64]

#: s of a sensor's samples searched for the first valid fit (as the self-calibrations).
WINDOW_S = 300.0
#: Valid samples between two solves (the tracker solves every 50 steps).
SOLVE_EVERY = 50


def first_hard_iron(
    stream: SensorStream,
    calibration: BodyCalibration,
    sensor: str,
    params: ArmEkfParams,
    window_s: float = WINDOW_S,
) -> Array | None:
    """The first solution (3,) µT in sensor axes of the tracker's own sphere fit
    (:func:`~threedarm_gui.core.arm_ekf.first_hard_iron_solution`, with ``params``' memory
    and spread test and the still pose's field norm of ``calibration``) over ``sensor``'s
    valid samples in ``stream``'s first ``window_s``, or None."""
    if len(stream) == 0:
        return None
    n = int(np.searchsorted(stream.t, stream.t[0] + window_s))
    ok = ~bad_samples(stream.acc[:n], stream.gyr[:n], stream.mag[:n])
    t, m = stream.t[:n][ok], stream.mag[:n][ok]
    calib = arm_ekf.calibration_vector(calibration)
    k = (UPPER, LOWER).index(sensor)
    # The rate sets only the low-pass coefficients, which the fit does not read.
    h = arm_ekf.first_hard_iron_solution(
        np.ascontiguousarray(t), np.ascontiguousarray(m), calib, params.vector(100.0), k,
        SOLVE_EVERY,
    )  # fmt: skip
    return None if not np.all(np.isfinite(h)) else np.asarray(h, dtype=np.float64)


def seeded_calibration(
    calibration: BodyCalibration, streams: dict[str, SensorStream], params: ArmEkfParams
) -> BodyCalibration:
    """``calibration`` with each sensor's :func:`first_hard_iron` where one is found (and the
    calibration has the still-pose references the tracker re-derives from it); ``params``:
    the tracker's ``ArmEkfParams``."""
    if calibration.still_field_upper_uT is None or calibration.still_field_lower_uT is None:
        return calibration
    found: dict[str, Any] = {}
    for sensor in (UPPER, LOWER):
        if sensor not in streams or calibration.hard_iron(sensor) is not None:
            continue
        h = first_hard_iron(streams[sensor], calibration, sensor, params)
        if h is not None:
            found[f"hard_iron_{sensor}_uT"] = h
    return dataclasses.replace(calibration, **found) if found else calibration


def hard_iron_seeded_config(streams: dict[str, SensorStream], config: Any) -> Any:
    """Batch: the ``TrackerConfig`` ``config`` with :func:`seeded_calibration`; unchanged for
    the per-sensor comparison filters, without a calibration yet, or without the tracker's
    hard-iron fit."""
    from threedarm_gui.core.pipeline import STREAMING_FILTERS

    if config.calibration is None or config.filter not in STREAMING_FILTERS:
        return config
    params = config.ekf_params()
    if not params.estimate_hard_iron:
        return config
    cal = seeded_calibration(config.calibration, streams, params)
    return config if cal is config.calibration else dataclasses.replace(config, calibration=cal)
