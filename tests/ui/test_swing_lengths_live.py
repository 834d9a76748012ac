"""Live: after the wizard's swing calibration, each time a self-calibration corrects the
gyros or the accelerometers, the app finds the swing's lengths again on the wizard's
recording corrected so far (in a worker thread), the running tracker takes them over, the
length boxes show them, and a heading refinement after them keeps them; a newer
calibration drops a run not yet finished."""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import numpy as np

from tests.fake_live_session import FakeLive
from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
from threedarm_gui.core.calibration_session.outcome import swing_outcome
from threedarm_gui.core.pipeline import TrackerConfig
from threedarm_gui.core.tracking_setup import tracking_setup
from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate
from threedarm_gui.ui.calibration_state import LENGTHS_KEY, CalibrationState

#: Still pose 10 s, a swing of up to 7 s, rest 5 s: the wizard's recording ends here (s).
WIZARD_S = 22.0


def _state() -> tuple[FakeLive, CalibrationState]:
    live = FakeLive()
    return live, CalibrationState(live, lambda cal: lambda: None)  # type: ignore[arg-type,return-value]


def _err_cm(cal: Any, cfg: SimConfig) -> tuple[float, float]:
    return (100 * abs(cal.upper_length_m - cfg.upper_length_m),
            100 * abs(cal.lower_length_m - cfg.lower_length_m))  # fmt: skip


def test_the_swings_lengths_are_found_again_on_each_correction(qtbot: Any) -> None:
    """The wizard's recording is raw (still pose, swing, rest: no elbow motion for the joint
    centres), so its lever arms carry the accelerometers' bias and the gyros' scale error;
    the live fits find both later. Each correction gives the lengths again, and with both
    they are those of the swing on corrected readings."""
    cfg = SimConfig(
        movement=MovementSpec(kind="swing", free_after=True), duration_s=80.0, seed=312,
        realism=Realism(("imu",)),
    )  # fmt: skip
    raw = simulate(cfg).streams
    t0 = min(float(s.t[0]) for s in raw.values())
    wizard = {n: s.until(t0 + WIZARD_S) for n, s in raw.items()}
    out = swing_outcome(wizard, upper_length_m=None, lower_length_m=None, side=cfg.side)
    assert out.ok and out.calibration is not None and out.lengths_again is not None
    c = out.calibration
    # The corrections the session's self-calibrations find (live, from the minutes after).
    streams, accel = accel_corrected_streams(raw, set())
    fits = {n: f for n, f in accel.fits.items() if f.applied}
    assert fits
    base = TrackerConfig(upper_length_m=c.upper_length_m, lower_length_m=c.lower_length_m,
                         side=cfg.side, calibration=c)  # fmt: skip
    found = tracking_setup(streams, base)
    assert found.gyro is not None and found.gyro.applied and found.config.calibration is not None
    matrices = {
        f"gyro_matrix_{n}": found.config.calibration.gyro_matrix(n) for n in ("upper", "lower")
    }
    live, state = _state()
    state.apply(c, out.to_json(), lengths_again=out.lengths_again)
    notices: list[str] = []
    state.notice.connect(notices.append)
    report = {n: {"applied": True, "max_deviation_pct": 2.0} for n in ("upper", "lower")}
    with qtbot.waitSignal(state.lengths_changed, timeout=30000) as gyro_first:
        state._on_gyro_calibrated(matrices, report)
    assert live.updates[-1].upper_length_m == gyro_first.args[0]
    accel_report = {n: f.to_json() for n, f in fits.items()}
    with qtbot.waitSignal(state.lengths_changed, timeout=30000) as both:
        state._on_accel_calibrated(fits, accel_report)
    cal = live.updates[-1]
    assert (cal.upper_length_m, cal.lower_length_m) == tuple(both.args)
    assert np.array_equal(cal.gyro_matrix_upper, matrices["gyro_matrix_upper"])
    assert state.quality is not None and state.quality[LENGTHS_KEY]["applied"]
    assert notices[-1].startswith("Segment lengths found again on the corrected readings")
    before, after = _err_cm(c, cfg), _err_cm(cal, cfg)
    print(f"lengths off by {before} cm from the raw wizard recording, {after} cm corrected")
    assert max(after) < 0.5 and sum(after) < 0.5 * sum(before), (before, after)
    # A heading refinement that started from the calibration before keeps the new lengths.
    refined = dataclasses.replace(c, lower_heading_offset_rad=0.1)
    state._on_heading_refined(refined, {"heading_correction_deg": 1.0})
    assert live.updates[-1].upper_length_m == cal.upper_length_m
    assert live.updates[-1].lower_heading_offset_rad == 0.1
    state.close()
    state.refinement.close()


def test_a_newer_calibration_drops_a_run_not_yet_finished(qtbot: Any) -> None:
    cfg = SimConfig(movement=MovementSpec(kind="swing"), seed=4)
    out = swing_outcome(simulate(cfg).streams, upper_length_m=None, lower_length_m=None,
                        side=cfg.side)  # fmt: skip
    assert out.calibration is not None
    c = out.calibration
    release = threading.Event()
    longer = dataclasses.replace(c, upper_length_m=c.upper_length_m + 0.05)

    def slow(cal: Any, fits: Any) -> tuple[Any, dict[str, Any]]:
        release.wait(10)
        return longer, {"applied": True, "upper_length_m": 0.3, "lower_length_m": 0.25}

    live, state = _state()
    changed: list[tuple[float, float]] = []
    state.lengths_changed.connect(lambda u, lo: changed.append((u, lo)))
    state.apply(c, None, lengths_again=slow)
    state._on_gyro_calibrated({"gyro_matrix_upper": np.eye(3)}, {"upper": {"applied": True,
                              "max_deviation_pct": 0.0}})  # fmt: skip
    run = state._lengths_run
    assert run is not None
    state.apply(c, None)  # e.g. the wizard again
    release.set()
    qtbot.waitUntil(run[0].done, timeout=5000)
    qtbot.wait(200)  # the poll would have taken it over by now
    assert not changed
    assert all(u.upper_length_m == c.upper_length_m for u in live.updates)
    state.close()
    state.refinement.close()


def test_the_length_boxes_show_the_new_lengths_without_restarting_the_tracker(
    window: Any,
) -> None:
    # A box's change restarts the tracker (a new still pose): the lengths the running
    # tracker took over are shown without that.
    changes: list[float] = []
    window.upper_len.valueChanged.connect(changes.append)
    window.lower_len.valueChanged.connect(changes.append)
    window.calibration_state.lengths_changed.emit(0.312, 0.257)
    assert abs(window.upper_len.value() - 0.312) < 1e-9
    assert abs(window.lower_len.value() - 0.257) < 1e-9
    assert not changes
