"""The calibration wizard walked end to end with real widgets and a simulated subject.

A good execution ends in tracking with the swing's lengths within 0.5 cm of the simulated
person's; each bad execution ends on the result page with the right advice, and Redo (with
the person now doing it well) ends in tracking. Screenshots of every page are saved (see
``conftest.screens``) to be looked at.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.qt_support import wait_for
from tests.ui.wizard.conftest import SIM_LOWER_M, SIM_UPPER_M, STILL_S
from threedarm_gui.core import quaternion as qt
from threedarm_gui.core.calibration_session.report_json import REFINEMENT_KEY
from threedarm_gui.ui.wizard import CalibrationWizard
from threedarm_gui.ui.wizard.wizard import (
    RESULT_PAGE,
    SENSORS_PAGE,
    STILL_PAGE,
    SUBJECT_PAGE,
    SWING_PAGE,
)

Shot = Callable[[Any, str], Path]


async def to_subject_page(wiz: CalibrationWizard, execution: str, shot: Shot | None = None) -> None:
    wiz.show()
    page = wiz.sensors_page
    assert wiz.currentId() == SENSORS_PAGE
    page.demo_button.click()
    await wait_for(page.isComplete, 20, "simulated sensors streaming")
    page.execution_box.setCurrentIndex(page.execution_box.findData(execution))
    assert wiz.execution == execution
    if shot is not None:
        await asyncio.sleep(0.3)
        page.tick()
        shot(wiz, "1_sensors")
    wiz.next()
    assert wiz.currentId() == SUBJECT_PAGE


def fill_subject(
    wiz: CalibrationWizard, mounting: str = "any", lengths: tuple[float, float] | None = None
) -> None:
    p = wiz.subject_page
    p.code_edit.setText("S01")
    (p.any_button if mounting == "any" else p.aligned_button).setChecked(True)
    if lengths is not None:
        p.upper_check.setChecked(True)
        p.lower_check.setChecked(True)
        p.upper_spin.setValue(100 * lengths[0])
        p.lower_spin.setValue(100 * lengths[1])
    else:
        p.upper_check.setChecked(False)
        p.lower_check.setChecked(False)
    assert p.isComplete()


async def through_still_and_swing(wiz: CalibrationWizard, shot: Shot | None, tag: str) -> None:
    """From the still pose to the result page (with mid-way screenshots)."""
    assert wiz.currentId() == STILL_PAGE
    if shot is not None:
        await wait_for(
            lambda: (
                wiz.session.phase_tracker is not None
                and wiz.session.phase_tracker.status.still_elapsed_s > 1
            ),
            20,
            "the countdown running",
        )
        wiz.still_page.tick()
        shot(wiz, f"3_still_pose{tag}")
    await wait_for(lambda: wiz.currentId() != STILL_PAGE, 40, "the end of the still pose")
    if wiz.currentId() == SWING_PAGE:
        if shot is not None:
            # The peak, not the angle now: on a loaded machine a whole swing can arrive
            # between two polls.
            await wait_for(
                lambda: (
                    wiz.session.phase_tracker is not None
                    and wiz.session.phase_tracker.status.peak_angle_deg > 45
                ),
                20,
                "the arm swinging",
            )
            wiz.swing_page.tick()
            shot(wiz, f"4_swing{tag}")
        await wait_for(lambda: wiz.currentId() == RESULT_PAGE, 40, "the end of the swing")
    assert wiz.currentId() == RESULT_PAGE


async def accept_and_track(window: Any, wiz: CalibrationWizard) -> None:
    finish = wiz.button(wiz.WizardButton.FinishButton)
    assert finish.isEnabled()
    finish.click()
    assert not wiz.isVisible()
    await wait_for(
        lambda: window.live.worker.phase == "tracking" and window.calibration is wiz_cal(wiz),
        20,
        "tracking with the wizard's calibration",
    )
    n = window.live.worker.poses.total
    await wait_for(lambda: window.live.worker.poses.total > n + 100, 20, "new poses")


def wizard_saved(store: Any, code: str) -> list[Any]:
    """The calibrations the wizard saved for ``code`` (the heading refined from the elbow
    afterwards is saved too, when it comes in time; those entries carry its report)."""
    return [e for e in store.for_subject(code) if REFINEMENT_KEY not in e.quality]


def wiz_cal(wiz: CalibrationWizard) -> Any:
    assert wiz.outcome is not None
    return wiz.outcome.calibration


def run(loop: Any, window: Any, coro: Any, timeout_s: float = 120) -> None:
    """Run the scenario on the qasync loop, then stop the sensors: no simulator task may
    be left waiting when the loop stops (Qt would step it outside the loop)."""

    async def scenario() -> None:
        try:
            await coro
        finally:
            await window.disconnect_sensors()

    loop.run_until_complete(asyncio.wait_for(scenario(), timeout_s))


def test_good_swing_execution_ends_in_tracking_with_estimated_lengths(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    window.show()
    wiz = CalibrationWizard(window, store=store, seed=3)

    async def go() -> None:
        await to_subject_page(wiz, "good", screens)
        fill_subject(wiz, "any", None)
        screens(wiz, "2_subject")
        wiz.next()
        await through_still_and_swing(wiz, screens, "")
        screens(wiz, "5_result_good")
        out = wiz.outcome
        assert out is not None and out.ok, str(out and out.report)
        assert out.method == "swing" and out.mounting == "any"
        cal = out.calibration
        assert cal is not None and cal.method == "swing"
        assert abs(cal.upper_length_m - SIM_UPPER_M) < 0.005
        assert abs(cal.lower_length_m - SIM_LOWER_M) < 0.005
        # The simulated person wore the sensors in a random orientation: the swing found it.
        from threedarm_gui.sim import Mounting

        true = Mounting.random(3)
        assert np.degrees(qt.angle_between(cal.upper_sensor_to_segment, true.upper)) < 3.0
        assert np.degrees(qt.angle_between(cal.lower_sensor_to_segment, true.lower)) < 3.0
        assert out.score >= 60
        assert "✔" in wiz.result_page.headline.text()
        await accept_and_track(window, wiz)
        assert window.subject_edit.text() == "S01"
        assert abs(window.upper_len.value() - cal.upper_length_m) < 1e-3
        # The swing's lengths wait for the gyro self-calibration to be found again.
        assert out.lengths_again is not None
        assert window.calibration_state._lengths_again is out.lengths_again

        # Recorded sessions keep the calibration and its quality report in the sidecar.
        window.toggle_recording()
        await asyncio.sleep(0.5)
        window.toggle_recording()
        sidecars = list((window.sessions_folder).glob("*.json"))
        assert len(sidecars) == 1
        meta = json.loads(sidecars[0].read_text())
        assert meta["calibration"]["method"] == "swing"
        assert meta["calibration"]["upper_length_m"] == pytest.approx(cal.upper_length_m)
        assert meta["calibration"]["quality"]["ok"] is True
        assert {c["name"] for c in meta["calibration"]["quality"]["checks"]} >= {
            "swing_plane",
            "sensors_order",
        }
        # …and in the saved calibrations, for reuse.
        saved = wizard_saved(store, "S01")
        assert len(saved) == 1 and saved[0].mounting == "any"

    run(loop, window, go())


BAD = {
    # execution: (first failed check, words the advice must contain)
    "moved": ("still_pose_steady", "moved during the still pose"),
    "small": ("swing_amplitude", "too small"),
    "out_of_plane": ("swing_plane", "coronal plane"),
    "swapped": ("sensors_order", "swapped"),
    "elbow_bent": ("elbow_straight", "elbow was bent"),
    "too_fast": ("swing_speed", "too fast"),
    # Too slow for the live detector: the swing page's timeout asks the calibration why.
    "too_slow": ("phases", "too slow"),
}


@pytest.mark.parametrize("execution", list(BAD))
def test_bad_execution_is_refused_with_advice_and_redo_works(
    execution: str, window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    window.show()
    wiz = CalibrationWizard(window, store=store, seed=1)
    name, words = BAD[execution]

    async def go() -> None:
        await to_subject_page(wiz, execution)
        fill_subject(wiz, "any", None)
        wiz.next()
        await through_still_and_swing(wiz, None, "")
        out = wiz.outcome
        assert out is not None and not out.ok
        first = out.first_failure
        assert first is not None and first.name == name, str(out.report)
        assert words in out.advice
        assert words in wiz.result_page.advice.text()
        assert out.score < 50
        assert not wiz.button(wiz.WizardButton.FinishButton).isEnabled()
        redo = wiz.button(wiz.WizardButton.CustomButton1)
        assert redo.isVisible()
        screens(wiz, f"5_result_{execution}")
        # Redo, this time done well: back to the still pose, then tracking.
        wiz.sensors_page.execution_box.setCurrentIndex(
            wiz.sensors_page.execution_box.findData("good")
        )
        redo.click()
        assert wiz.currentId() == STILL_PAGE
        await through_still_and_swing(wiz, None, "")
        assert wiz.outcome is not None and wiz.outcome.ok, str(wiz.outcome.report)
        await accept_and_track(window, wiz)

    run(loop, window, go())


def test_identification_finds_swapped_sensors_and_exchanges_them(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    window.show()
    wiz = CalibrationWizard(window, store=store, seed=2)

    async def go() -> None:
        await to_subject_page(wiz, "swapped")
        wiz.back()
        page = wiz.sensors_page
        # A person clicks once the button is enabled (the page's tick enables it).
        await wait_for(page.identify_button.isEnabled, 10, "the identify button enabled")
        page.identify_button.click()
        assert wiz.session.identifier is not None
        await wait_for(lambda: wiz.session.identifier is None, 30, "the identification")
        assert "other way round" in wiz.session.identification_text
        await wait_for(page.isComplete, 20, "streaming again after the exchange")
        page.tick()
        screens(wiz, "1_sensors_identified_swapped")
        # The exchanged labels make the swapped person's swing calibrate correctly.
        wiz.next()
        fill_subject(wiz, "any", None)
        wiz.next()
        await through_still_and_swing(wiz, None, "")
        out = wiz.outcome
        assert out is not None and out.ok, str(out.report)
        assert out.calibration is not None
        assert abs(out.calibration.lower_length_m - SIM_LOWER_M) < 0.005
        # A second identification now finds them the right way round.
        while wiz.currentId() != SENSORS_PAGE:
            wiz.back()
        await wait_for(page.identify_button.isEnabled, 10, "the identify button enabled")
        page.identify_button.click()
        await wait_for(lambda: wiz.session.identifier is None, 30, "the identification")
        assert "✔" in wiz.session.identification_text

    run(loop, window, go())


def test_aligned_mounting_calibrates_from_the_still_pose_alone(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    window.show()
    wiz = CalibrationWizard(window, store=store)

    async def go() -> None:
        await to_subject_page(wiz, "good")
        fill_subject(wiz, "aligned", (SIM_UPPER_M, SIM_LOWER_M))
        # Aligned: the lengths cannot be left out.
        assert not wiz.subject_page.upper_check.isEnabled()
        screens(wiz, "2_subject_aligned")
        wiz.next()
        await through_still_and_swing(wiz, screens, "_aligned")
        assert wiz.swing_page.figure.animating is False
        screens(wiz, "5_result_aligned")
        out = wiz.outcome
        assert out is not None and out.ok and out.method == "aligned", str(out and out.report)
        assert out.calibration is not None and out.calibration.method == "aligned"
        assert out.calibration.upper_length_m == pytest.approx(SIM_UPPER_M)
        await accept_and_track(window, wiz)

    run(loop, window, go())


def test_moving_during_the_still_pose_restarts_the_countdown_then_gives_advice(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    """With the full 10 s still pose a swaying person never completes it: after three
    restarts the result page says so (aligned mounting: no swing)."""
    window.show()
    wiz = CalibrationWizard(window, store=store, still_s=10.0)

    async def go() -> None:
        await to_subject_page(wiz, "moved")
        fill_subject(wiz, "aligned", (SIM_UPPER_M, SIM_LOWER_M))
        wiz.next()
        await wait_for(lambda: wiz.session.still_restarts >= 1, 40, "a restart")
        wiz.still_page.tick()
        screens(wiz, "3_still_pose_moved")
        await wait_for(lambda: wiz.currentId() == RESULT_PAGE, 60, "giving up")
        out = wiz.outcome
        assert out is not None and not out.ok
        assert out.first_failure is not None and out.first_failure.name == "still_pose_steady"
        assert "restarted 3 times" in out.advice
        screens(wiz, "5_result_kept_moving")

    run(loop, window, go())


def test_previous_calibration_is_reapplied_after_a_still_pose(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    window.show()
    first = CalibrationWizard(window, store=store, seed=4)

    async def go() -> None:
        await to_subject_page(first, "good")
        fill_subject(first, "any", None)
        first.next()
        await through_still_and_swing(first, None, "")
        await accept_and_track(window, first)
        assert len(wizard_saved(store, "S01")) == 1

        again = CalibrationWizard(window, store=store, seed=4)
        await to_subject_page(again, "good")
        p = again.subject_page
        p.code_edit.setText("S01")
        assert p.previous_check.isEnabled() and p.previous_box.count() >= 1
        p.previous_check.setChecked(True)
        assert not p.aligned_button.isEnabled()  # the mounting is the saved one
        screens(again, "2_subject_previous")
        again.next()
        assert again.mode == "previous" and again.previous is not None
        previous = again.previous.body_calibration()  # the newest: the wizard's, or refined
        await through_still_and_swing(again, None, "")
        out = again.outcome
        assert out is not None and out.ok and out.method == "previous", str(out and out.report)
        cal = out.calibration
        assert cal is not None
        np.testing.assert_allclose(cal.upper_sensor_to_segment, previous.upper_sensor_to_segment)
        assert cal.upper_length_m == previous.upper_length_m
        # The heading comes from today's still pose: same room, same sensors (and hard
        # iron) as the first calibration, the simulated person facing the same way.
        err = np.degrees(qt.angle_between(cal.q_enu_gb, previous.q_enu_gb))
        assert err < 3.0, err
        await accept_and_track(window, again)
        assert len(wizard_saved(store, "S01")) == 1  # reapplying does not add an entry

    run(loop, window, go())


def test_still_s_default_matches_the_window(window: Any, store: Any) -> None:
    wiz = CalibrationWizard(window, store=store)
    assert wiz.still_s == STILL_S
    wiz.close()


def test_ctrl_k_opens_the_wizard_from_the_main_window(window: Any, qtbot: Any) -> None:
    from PySide6.QtGui import QKeySequence

    assert window.calibrate_action.shortcut() == QKeySequence("Ctrl+K")
    window.calibrate_action.trigger()
    wiz = window._wizard
    assert isinstance(wiz, CalibrationWizard) and wiz.isVisible()
    window.calibrate_action.trigger()  # a second press brings the same wizard forward
    assert window._wizard is wiz
    wiz.reject()
    assert not wiz.isVisible()


def test_left_arm_good_execution(window: Any, loop: Any, store: Any, screens: Shot) -> None:
    window.show()
    wiz = CalibrationWizard(window, store=store, seed=6)

    async def go() -> None:
        wiz.show()
        page = wiz.sensors_page
        page.demo_button.click()
        await wait_for(page.isComplete, 20, "simulated sensors streaming")
        page.left_button.setChecked(True)  # the simulated person changes to the left arm
        await wait_for(lambda: page.isComplete() and window.sim_arm.settings.side == "left",
                       20, "the left-armed person streaming")  # fmt: skip
        assert window.side_box.currentText() == "left"
        wiz.next()
        fill_subject(wiz, "any", None)
        wiz.next()
        await through_still_and_swing(wiz, screens, "_left")
        out = wiz.outcome
        assert out is not None and out.ok, str(out and out.report)
        assert out.calibration is not None and out.calibration.side == "left"
        assert abs(out.calibration.upper_length_m - SIM_UPPER_M) < 0.005
        assert abs(out.calibration.lower_length_m - SIM_LOWER_M) < 0.005
        await accept_and_track(window, wiz)

    run(loop, window, go())


def test_a_swing_too_slow_is_told_live_and_reported_once_the_arm_is_down(
    window: Any, loop: Any, store: Any, screens: Shot
) -> None:
    from threedarm_gui.devices.sim_scenarios import SWING_LEAD_IN_S, TOO_SLOW_S
    from threedarm_gui.ui.wizard.wizard import SWING_TIMEOUT_S

    window.show()
    wiz = CalibrationWizard(window, store=store, seed=1)
    texts: list[str] = []

    async def go() -> None:
        await to_subject_page(wiz, "too_slow")
        fill_subject(wiz, "any", None)
        wiz.next()
        await wait_for(lambda: wiz.currentId() == SWING_PAGE, 40, "the swing page")
        t_swing = wiz.session.buffer.last_t()

        def status() -> bool:
            texts.append(wiz.swing_page.status.text())
            return "Swing faster" in texts[-1]

        await wait_for(status, 40, "the live 'swing faster' hint")
        wiz.swing_page.tick()
        screens(wiz, "4_swing_too_slow")
        await wait_for(lambda: wiz.currentId() == RESULT_PAGE, 60, "the result page")
        waited = wiz.session.buffer.last_t() - t_swing
        # Reported once the arm is back down, not after the page's timeout.
        assert waited < SWING_TIMEOUT_S, waited
        assert waited > SWING_LEAD_IN_S + 0.5 * TOO_SLOW_S
        out = wiz.outcome
        assert out is not None and not out.ok
        assert out.first_failure is not None and out.first_failure.name == "phases"
        assert "too slow" in out.advice and "too slow" in wiz.result_page.advice.text()

    run(loop, window, go())


def test_a_cancelled_wizard_gives_the_simulated_person_back_as_before(
    window: Any, loop: Any, store: Any
) -> None:
    from threedarm_gui.devices.simulated import default_simulator_factory

    window.show()
    wiz = CalibrationWizard(window, store=store, seed=1)

    async def go() -> None:
        await to_subject_page(wiz, "swapped")  # the person now wears the sensors swapped
        arm = window.sim_arm
        assert arm.simulator_factory is not default_simulator_factory
        fill_subject(wiz, "any", None)
        wiz.next()
        assert wiz.currentId() == STILL_PAGE
        await asyncio.sleep(0.5)
        wiz.reject()
        assert arm is window.sim_arm
        assert arm.simulator_factory is default_simulator_factory
        assert arm.scenario.movement == "free" and arm.scenario.params == {"still_s": STILL_S}
        await wait_for(lambda: window.live.worker.phase == "tracking", 30, "tracking again")

    run(loop, window, go())


def test_opening_and_closing_the_wizard_does_not_grow_memory(window: Any, qtbot: Any) -> None:
    """50 open/close cycles from the main window: the resident memory grows by ≤ 10 MB."""
    import gc
    import resource

    from PySide6.QtCore import QCoreApplication, QEvent

    def cycle() -> None:
        window.open_calibration_wizard()
        wiz = window._wizard
        qtbot.waitExposed(wiz)
        wiz.reject()
        QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete.value)
        QCoreApplication.processEvents()

    def rss_mb() -> float:
        gc.collect()
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize() / 2**20

    window.show()
    for _ in range(5):  # first-use allocations (fonts, styles, caches)
        cycle()
    before = rss_mb()
    for _ in range(50):
        cycle()
    grown = rss_mb() - before
    print(f"memory after 50 wizard open/close cycles: {grown:+.1f} MB")
    assert grown <= 10.0, grown
