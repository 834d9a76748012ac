"""The interface every per-sensor orientation filter follows.

A filter estimates ``q_ES``: the orientation of the sensor frame S relative to an earth
frame E with z up (scalar first, Hamilton; ``v_E = q_ES ⊗ v_S ⊗ q_ES*``, see
``threedarm_gui.core.quaternion``). With the magnetometer E is ENU (x east, y north,
z up); without it (6D) E's heading is arbitrary but constant.

Inputs are in sensor axes: gyroscope rad/s, accelerometer specific force m/s² (at rest
the up axis reads about +9.81), magnetometer µT (any unit works; only directions and
relative norms are used). All filters run at one fixed sample time ``ts`` (s).
``step`` (one sample) and ``run`` (arrays of N samples) run the same code, so a live
stream and a file give the same output sample for sample.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class OrientationFilter(Protocol):
    """A streaming per-sensor orientation filter (sensor→earth quaternion out)."""

    @property
    def ts(self) -> float:
        """Sample time in s."""
        ...

    @property
    def use_mag(self) -> bool:
        """True for 9D (heading from the magnetometer), False for 6D."""
        ...

    def reset(self) -> None:
        """Forget everything: the next sample starts a new estimate."""
        ...

    def step(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> Array:
        """Process one sample (each (3,)); return ``q_ES`` (4,)."""
        ...

    def run(self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None) -> Array:
        """Process N samples (each (N, 3)) continuing from the current state; ``q_ES`` (N, 4)."""
        ...


def as_samples(x: ArrayLike, n: int | None, what: str) -> Array:
    """``x`` as a C-contiguous float64 (N, 3) array; ``ValueError`` naming ``what`` if not."""
    a = np.ascontiguousarray(np.asarray(x, dtype=np.float64))
    if a.ndim != 2 or a.shape[1] != 3 or (n is not None and a.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(N, 3)"
        raise ValueError(f"{what} must have shape {want}, got {a.shape}")
    return a


def check_ts(ts: float) -> float:
    """The sample time as float; ``ValueError`` unless finite and > 0."""
    t = float(ts)
    if not np.isfinite(t) or t <= 0.0:
        raise ValueError(f"sample time must be a positive number of seconds, got {ts!r}")
    return t
