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

The fit is the tracker's own (``|m|² = 2 m·h + c``, linear in ``h`` and ``c``, the normal
equations decaying with ``hard_iron_tau_s``), solved every ``SOLVE_EVERY`` valid samples
until the first solution that passes the tracker's own tests (field spread about its mean
at least ``hard_iron_min_spread`` × |B| on every axis; sphere radius within 50 % of the
still pose's |B|), within the first ``WINDOW_S``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core.body_calibration import BodyCalibration
from threedarm_gui.core.samples import LOWER, UPPER, SensorStream
from threedarm_gui.core.screening import bad_samples

Array = NDArray[np.float64]

#: s of a sensor's samples searched for the first valid fit (as the self-calibrations).
WINDOW_S = 300.0
#: Valid samples between two solves (the tracker solves every 50 steps).
SOLVE_EVERY = 50
#: Largest relative difference between the sphere's radius and the still pose's |B|.
RADIUS_TOL = 0.5


def first_hard_iron(
    stream: SensorStream,
    field_norm_uT: float,
    *,
    tau_s: float,
    min_spread: float,
    window_s: float = WINDOW_S,
) -> Array | None:
    """The first valid sphere-fit solution (3,) µT in sensor axes over ``stream``'s first
    ``window_s``, or None: ``field_norm_uT`` is the still pose's raw field norm (the sphere's
    expected radius), ``tau_s`` the fit's memory, ``min_spread`` the field spread needed on
    every axis as a fraction of it (the tracker's ``hard_iron_*`` parameters)."""
    if not (math.isfinite(field_norm_uT) and field_norm_uT > 0.0) or len(stream) == 0:
        return None
    n = int(np.searchsorted(stream.t, stream.t[0] + window_s))
    t, m = stream.t[:n], stream.mag[:n]
    ok = ~bad_samples(stream.acc[:n], stream.gyr[:n], m)
    t, m = t[ok], m[ok]
    if len(t) < SOLVE_EVERY:
        return None
    # Decay exp(-(t_now - t_i)/tau): weights exp((t_i - t0)/tau); the solution and the
    # spread test are unchanged by the common factor exp(-(t_now - t0)/tau). Summed block
    # by block (no (N, 4, 4) table).
    w = np.exp((t - t[0]) / tau_s)
    need = (min_spread * field_norm_uT) ** 2
    s = np.zeros((4, 4))
    g = np.zeros(4)
    for j in range(0, len(t) - SOLVE_EVERY + 1, SOLVE_EVERY):
        mb, wb = m[j : j + SOLVE_EVERY], w[j : j + SOLVE_EVERY]
        phi = np.column_stack([2.0 * mb, np.ones(len(mb))])  # (SOLVE_EVERY, 4)
        s += phi.T @ (wb[:, None] * phi)
        g += phi.T @ (wb * np.einsum("ij,ij->i", mb, mb))
        mean = s[:3, 3] / (2.0 * s[3, 3])
        cov = s[:3, :3] / (4.0 * s[3, 3]) - np.outer(mean, mean)
        if np.linalg.eigvalsh(cov)[0] < need:
            continue
        sol = np.linalg.solve(s, g)
        radius2 = sol[3] + float(sol[:3] @ sol[:3])
        if radius2 <= 0.0 or abs(math.sqrt(radius2) / field_norm_uT - 1.0) > RADIUS_TOL:
            continue
        return np.asarray(sol[:3], dtype=np.float64)
    return None


def seeded_calibration(
    calibration: BodyCalibration, streams: dict[str, SensorStream], params: Any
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
        h = first_hard_iron(
            streams[sensor],
            float(getattr(calibration, f"mag_norm_{sensor}_uT")),
            tau_s=params.hard_iron_tau_s,
            min_spread=params.hard_iron_min_spread,
        )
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
