"""The aligned refinement across radio gaps.

The hinge fit integrates both gyros from the still pose. Over BLE a gap comes every few
seconds, usually before the free movement starts (in the calibration swing or the rest
after it), and a fit that ended at the first gap refused on most such sessions. These tests
cut gaps into sessions whose gap-free fit is known and check what the fit keeps.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import threedarm_gui.core.aligned_refinement as ar
from threedarm_gui.core.aligned_refinement import aligned_calibration
from threedarm_gui.core.samples import SensorStream
from threedarm_gui.core.swing_calibration.signals import CommonGrid
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.sim.simulate import ArmSimulator


def _config(seed: int, effects: tuple[str, ...] = ("strap", "clock")) -> SimConfig:
    # As the accuracy benchmark's sessions: still pose, the calibration swing, a rest, then
    # a minute of free movement (with this seed: the swing 10-13 s, the rest to 18 s).
    return SimConfig(
        movement=MovementSpec(kind="swing", free_after=True), seed=seed,
        duration_s=82.0, realism=Realism(effects),
    )  # fmt: skip


def _without(stream: SensorStream, *spans: tuple[float, float]) -> SensorStream:
    keep = np.ones(len(stream), dtype=bool)
    for a, b in spans:
        keep &= ~((stream.t >= a) & (stream.t < b))
    return SensorStream(stream.t[keep], stream.acc[keep], stream.gyr[keep], stream.mag[keep],
                        {k: v[keep] for k, v in stream.extra.items()})  # fmt: skip


def _cut(
    streams: dict[str, SensorStream], **spans: list[tuple[float, float]]
) -> dict[str, SensorStream]:
    return {n: _without(s, *spans.get(n, [])) for n, s in streams.items()}


def _lengths(cfg: SimConfig) -> dict[str, float]:
    return {"upper_length_m": cfg.upper_length_m, "lower_length_m": cfg.lower_length_m}


SEED = 7


@pytest.fixture(scope="module")
def session() -> tuple[SimConfig, dict[str, SensorStream]]:
    cfg = _config(SEED)
    return cfg, simulate(cfg).streams


def test_one_sensors_gaps_in_the_swing_and_the_rest_are_bridged(session) -> None:
    cfg, streams = session
    _, clean = aligned_calibration(streams, **_lengths(cfg))
    assert clean.ok, clean.reason
    cut = _cut(streams, lower=[(11.0, 11.3), (14.0, 14.2)], upper=[(16.0, 16.1)])
    _, report = aligned_calibration(cut, **_lengths(cfg))
    assert report.ok, report.reason
    assert report.hinge_fit is not None and report.hinge_fit.stretches == 1  # all bridged
    assert report.relative_heading_deg == pytest.approx(clean.relative_heading_deg, abs=0.5)
    # Held across a gap in the swing, the relative orientation keeps the clock offset's
    # lag of that moment (τ·ω, about 3° at the swing's 2 rad/s): the residuals grow, and
    # with them the standard error, still far inside the 1° limit.
    assert report.relative_std_deg < 3.0 * clean.relative_std_deg
    assert report.applied == clean.applied
    assert report.lower_time_offset_s == pytest.approx(clean.lower_time_offset_s, abs=0.003)


def test_a_gap_while_the_elbow_moves_ends_the_stretch_from_the_pose(session, monkeypatch) -> None:
    cfg, streams = session
    # The swing's gap is bridged, the one in the free movement is not: the fit has the
    # stretch from the pose to 40 s and the one after the gap.
    ends: list[float] = []
    real = ar.bridge_still_elbow_gaps

    def spy(grid: CommonGrid, a: int, *args: Any) -> int:
        end = real(grid, a, *args)
        ends.append(float(grid.t[end]))
        return end

    monkeypatch.setattr(ar, "bridge_still_elbow_gaps", spy)
    cut = _cut(streams, lower=[(11.0, 11.3), (40.0, 40.4)])
    _, report = aligned_calibration(cut, **_lengths(cfg))
    assert ends == [pytest.approx(40.0, abs=0.05)]
    assert report.hinge_fit is not None and report.hinge_fit.stretches == 2


def test_both_sensors_gone_in_the_swing_still_give_the_clock_and_say_why_not_the_turn(
    session,
) -> None:
    # Both sensors missing together cannot be bridged: the stretch from the pose ends in
    # the swing, before any elbow motion, so the forearm's turn φ (defined at the pose) is
    # not seen; the stretches after the gap still pin the elbow axis and the clock offset.
    cfg, streams = session
    cut = _cut(streams, lower=[(11.5, 11.9)], upper=[(11.5, 11.9)])
    cal, report = aligned_calibration(cut, **_lengths(cfg))
    failed = [c.name for c in report.checks.checks if not c.passed and c.severity == "error"]
    assert failed == ["relative_heading_precision"], report.reason
    assert "before the first radio gap" in report.reason
    assert math.isinf(report.relative_std_deg)
    assert report.applied[1] is False
    assert report.hinge_fit is not None and report.hinge_fit.stretches >= 1
    clocks = ArmSimulator(cfg).clocks
    t = np.array([40.0])
    truth = float(clocks["lower"](t)[0] - clocks["upper"](t)[0])
    assert report.lag_applied, report.lower_time_offset_std_s
    assert cal.lower_time_offset_s == pytest.approx(truth, abs=0.005)
    # OUT.json's heading_refinement says so: no standard error for φ, the clock applied.
    from threedarm_gui.core.calibration_session.report_json import refinement_to_json

    d = refinement_to_json(report)
    assert d["stretches"] == report.hinge_fit.stretches and d["relative_std_deg"] is None
    assert d["applied"]["clock_offset"] is True and d["applied"]["relative_heading"] is False


def test_a_gap_in_the_still_pose_leaves_the_gyro_bias_to_the_whole_rest(session) -> None:
    """A gap 7 s into the 10 s pose moves the integration's start past it; the gyro bias
    still comes from the whole rest. From the 3 s after the gap alone it would carry the
    sway's net turn over them, and the relative orientation would drift by degrees in a
    minute (a forearm turn found where there is none)."""
    cfg, streams = session
    _, clean = aligned_calibration(streams, **_lengths(cfg))
    cut = _cut(streams, upper=[(7.1, 7.4)])
    _, report = aligned_calibration(cut, **_lengths(cfg))
    assert report.ok, report.reason
    assert report.relative_heading_deg == pytest.approx(clean.relative_heading_deg, abs=0.3)
    assert report.relative_std_deg < 2.0 * clean.relative_std_deg
    assert report.applied == clean.applied
