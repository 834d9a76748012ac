"""A segment whose sensor is missing turns with the other segment while it coasts: the
forearm with the upper arm, the upper arm with the part of the forearm's rate the elbow
cannot make and the share of the rest the shoulder had over the recent movement."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.stream_cuts import angle_deg, cut
from threedarm_gui.core.arm_ekf import ArmEkfParams
from threedarm_gui.core.pipeline import ProcessResult, TrackerConfig, process_session
from threedarm_gui.sim import MovementSpec, SimConfig, SimResult, simulate

OUTAGE_S = 1.5


def fastest_start(res: SimResult, segment: str, t_min: float) -> float:
    """The start of the OUTAGE_S window (after ``t_min``) in which ``segment`` turns most."""
    tr = res.truth
    q = tr.q_upper_gb if segment == "upper" else tr.q_lower_gb
    turn = angle_deg(q[1:], q[:-1])
    n = round(OUTAGE_S / float(np.median(np.diff(tr.t))))
    moved = np.convolve(turn, np.ones(n), mode="valid")
    ok = tr.t[: moved.size] >= t_min
    return float(tr.t[: moved.size][ok][np.argmax(moved[ok])])


def track(res: SimResult, sensor: str, t0: float, follow: bool) -> ProcessResult:
    streams = dict(res.streams)
    streams[sensor] = cut(streams[sensor], t0, t0 + OUTAGE_S)
    ekf = dataclasses.replace(ArmEkfParams(), coast_with_other_segment=follow)
    # Live behaviour: no backward run over the outage.
    return process_session(streams, TrackerConfig(ekf=ekf, smooth_outages=False))


def error_inside(res: SimResult, out: ProcessResult, segment: str, t0: float) -> float:
    sel = (out.t >= t0) & (out.t < t0 + OUTAGE_S)
    truth = res.truth.at(out.t[sel])
    q_true = truth.q_upper_gb if segment == "upper" else truth.q_lower_gb
    q = out.q_upper if segment == "upper" else out.q_lower
    return float(angle_deg(q[sel], q_true).mean())


@pytest.fixture(scope="module")
def abduction() -> SimResult:
    # Test 1: the straight arm raised sideways and lowered, the elbow still.
    return simulate(SimConfig(movement=MovementSpec(kind="test1"), seed=3))


@pytest.fixture(scope="module")
def elbow_exercise() -> SimResult:
    return simulate(SimConfig(movement=MovementSpec(kind="flexpron"), duration_s=40.0, seed=3))


def test_a_coasting_forearm_turns_with_the_upper_arm(abduction) -> None:
    t0 = fastest_start(abduction, "upper", 12.0)
    held = error_inside(abduction, track(abduction, "lower", t0, False), "lower", t0)
    follows = error_inside(abduction, track(abduction, "lower", t0, True), "lower", t0)
    # Standing still in GB, the forearm is left behind by the whole abduction in the window
    # (39° mean error here, 0.4° following the upper arm).
    assert held > 10.0, held
    assert follows < 0.2 * held, (held, follows)


def test_a_coasting_upper_arm_does_not_take_the_elbows_flexion(elbow_exercise) -> None:
    """In an elbow exercise the forearm turns about the elbow's axes only: the upper arm,
    coasting through an outage of its sensor, must stay where it is (given all of the
    forearm's rate, it had turned with the flexion: 85° mean error in this window). Held
    still, as without the following, it is 1.3° off here (its sway)."""
    t0 = fastest_start(elbow_exercise, "lower", 20.0)
    out = track(elbow_exercise, "upper", t0, True)
    assert error_inside(elbow_exercise, out, "upper", t0) < 3.0
