"""Shared synthetic IMU data for the filter tests (ground truth known exactly)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from threedarm_gui.core import quaternion as qm

Array = NDArray[np.float64]

#: Earth field in ENU, µT (dip about −65°, like central Europe but pointing down-north).
EARTH_FIELD_UT = np.array([0.0, 20.0, -43.0])
GRAVITY = 9.81
BROAD_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "broad-dev"


def synthetic_motion(
    seconds: float = 20.0, ts: float = 0.01, seed: int = 0, rest_s: float = 2.0
) -> tuple[Array, Array, Array, Array]:
    """Smooth random rotation after ``rest_s`` of rest: (q_true (N,4), gyr, acc, mag).

    Exact sensors (no noise, no bias): gyr (N,3) rad/s body rate, acc = R^T·(0,0,g)
    (pure rotation, no linear acceleration), mag = R^T·EARTH_FIELD_UT.
    """
    rng = np.random.default_rng(seed)
    n = round(seconds / ts)
    t = np.arange(n) * ts
    freqs = rng.uniform(0.1, 0.5, size=(3, 3))
    amps = rng.uniform(0.3, 1.0, size=(3, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(3, 3))
    w = np.zeros((n, 3))
    for j in range(3):
        w[:, j] = np.sum(amps[j] * np.sin(2 * np.pi * freqs[j] * t[:, None] + phase[j]), axis=1)
    w[t < rest_s] = 0.0
    q = np.empty((n, 4))
    q[0] = qm.normalize(np.array([0.9, 0.1, -0.2, 0.3]))
    for i in range(1, n):
        q[i] = qm.normalize(qm.multiply(q[i - 1], qm.from_rotvec(w[i] * ts)))
    # gyr[i] is the rate that took q[i-1] to q[i] (the filters integrate before correcting).
    gyr = np.vstack([np.zeros((1, 3)), w[1:]])
    acc = qm.rotate(qm.conjugate(q), np.array([0.0, 0.0, GRAVITY]))
    mag = qm.rotate(qm.conjugate(q), EARTH_FIELD_UT)
    return q, gyr, acc, mag


@pytest.fixture(scope="session")
def motion() -> tuple[Array, Array, Array, Array]:
    return synthetic_motion()


def broad_or_skip() -> Path:
    if not (BROAD_DIR / "README.md").is_file():
        pytest.skip(f"BROAD dev data not found at {BROAD_DIR} (shared data absent)")
    return BROAD_DIR


@pytest.fixture(scope="session")
def make_motion():  # type: ignore[no-untyped-def]
    """The ``synthetic_motion`` function, for tests that need other lengths or seeds."""
    return synthetic_motion


BroadTrial = tuple[float, Array, Array, Array, Array, NDArray[np.bool_]]


def load_broad(data: Path, name: str) -> BroadTrial:
    """(ts s, gyr, acc, mag, q_ref (N,4), movement (N,)) of one BROAD trial."""
    from threedarm_gui.storage.session_reader import read_session

    stream = read_session(data / f"{name}.csv").stream("upper")
    truth = np.loadtxt(data / f"{name}.truth.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(truth) == len(stream)
    ts = float(np.median(np.diff(stream.t)))
    return ts, stream.gyr, stream.acc, stream.mag, truth[:, 1:5], truth[:, 5] > 0.5


@pytest.fixture(scope="session")
def broad():  # type: ignore[no-untyped-def]
    """``broad(name)`` → BroadTrial; skips the test when the shared data are absent."""
    data = broad_or_skip()
    return lambda name: load_broad(data, name)


@pytest.fixture(scope="session")
def broad_names() -> list[str]:
    data = broad_or_skip()
    return sorted(p.name[: -len(".truth.csv")] for p in data.glob("*.truth.csv"))
