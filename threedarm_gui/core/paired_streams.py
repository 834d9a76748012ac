"""Both sensors' readings on one time line: what the batch tracker runs the EKF over."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass
class PairedStreams:
    """Both sensors on one time line (``core.pipeline.pair_streams``): t (N,) s, then (N, 3)
    arrays in sensor axes (m/s², rad/s, µT; NaN rows: bad or missing upper samples, missing
    forearm samples); ``outlier`` (N,): a bad sample was skipped at that row (upper) or
    since the previous row (forearm)."""

    t: Array
    acc_u: Array
    gyr_u: Array
    mag_u: Array
    acc_l: Array
    gyr_l: Array
    mag_l: Array
    outlier: NDArray[np.bool_]
