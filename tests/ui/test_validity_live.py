"""The live app marks what it does not measure: a simulated sensor outage drives the real
window, and the 3D arm (stripes, status line) and the plots (shading, a break in the
lines) show it while it lasts and not before or after."""

from __future__ import annotations

import asyncio
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import qasync

from tests.qt_support import live_main_window, wait_for
from tests.ui.conftest import STILL_S
from threedarm_gui.core.validity import Validity
from threedarm_gui.devices.simulated import (
    Scenario,
    SimSettings,
    Simulator,
    default_simulator_factory,
)
from threedarm_gui.ui.arm_view import COASTING_RGBA
from threedarm_gui.ui.main_window import MainWindow

pytestmark = pytest.mark.gl


@pytest.fixture
def window(qtbot: Any, loop: qasync.QEventLoop, tmp_path: Path) -> Iterator[MainWindow]:
    """The main window on simulated sensors in real time: the tracker keeps up on a busy
    machine, so what is drawn is what the sensors sent a moment ago."""
    yield from live_main_window(qtbot, loop, tmp_path, time_scale=1.0, still_s=STILL_S)


class Outage:
    """Simulators whose samples of the sensors in ``silent`` never arrive (a radio outage
    the test switches on and off)."""

    def __init__(self) -> None:
        self.silent: set[str] = set()

    def factory(self, settings: SimSettings, scenario: Scenario) -> Simulator:
        sim = default_simulator_factory(settings, scenario)
        outage = self

        class Filtered:
            def advance(self, t_end_s: float) -> list[Any]:
                return [s for s in sim.advance(t_end_s) if s.sensor not in outage.silent]

        return Filtered()


def stripe_pixels(img: np.ndarray) -> int:
    """Pixels of the coasting stripes' colour."""
    target = np.array(COASTING_RGBA[:3]) * 255
    return int(np.all(np.abs(img.astype(float) - target) < 30, axis=-1).sum())


def test_a_sensor_outage_is_marked_on_the_live_arm_and_plots(
    gl_ok: None,
    window: MainWindow,
    loop: qasync.QEventLoop,
    qtbot: Any,
    screens_dir: Path,
    grab_rgb: Callable[[Any, Path], np.ndarray],
) -> None:
    window.resize(1280, 800)
    window.show()
    qtbot.waitExposed(window)
    window.plots.window_box.setValue(4.0)  # a past outage leaves the plots' window sooner
    outage = Outage()
    banner = window.validity.banner
    view = window.arm_view

    def plotted_spans() -> list[int]:
        return [k for _a, _b, k in window.plots.shown_spans]

    def screenshot(name: str) -> np.ndarray:
        window.screen().grabWindow(0).save(str(screens_dir / f"{name}_window.png"))
        return grab_rgb(view, screens_dir / f"{name}_arm.png")

    async def scenario() -> None:
        arm = window.devices.new_sim_arm("free")
        arm.simulator_factory = outage.factory
        await window.connect_sources(dict(arm.sources))
        await wait_for(lambda: window.live.worker.phase == "tracking", 60, "calibration")
        await asyncio.sleep(1.5)
        # Measured: nothing is marked. (Waited for, not asserted at once: on a loaded machine
        # the event loop can miss the sensors for the 0.5 s that counts as silence, and the
        # banner then says so, truthfully, for a moment.)
        await wait_for(
            lambda: banner.isHidden() and view.mark_codes == (Validity.OK, Validity.OK),
            15,
            "nothing marked while measured",
        )
        assert plotted_spans() == []
        assert stripe_pixels(screenshot("measured")) < 20

        # The forearm sensor goes silent: the forearm is estimated, and says so.
        outage.silent = {"lower"}
        await wait_for(lambda: "position estimated" in banner.text(), 20, "the outage marked")
        await asyncio.sleep(1.0)
        await wait_for(
            lambda: (
                banner.isVisible()
                and re.match(r"Forearm sensor: no data for \d+\.\d s", banner.text()) is not None
            ),
            10,
            "the forearm alone marked",
        )
        assert "forearm position estimated" in banner.text()
        assert view.mark_codes == (Validity.OK, Validity.COASTING)
        assert Validity.COASTING in plotted_spans()
        _x, y = window.plots.wrist_curves[0].getData()
        assert np.isnan(y[-20:]).all(), "the estimated wrist is not drawn as a measurement"
        assert np.isfinite(y[: len(y) // 4]).any()
        assert stripe_pixels(screenshot("forearm_outage")) > 50

        outage.silent = set()
        await wait_for(
            lambda: banner.isHidden() and view.mark_codes == (0, 0), 30, "the forearm back"
        )
        # The upper-arm sensor goes silent: no pose comes, the arm stays where it was.
        outage.silent = {"upper"}
        await wait_for(lambda: "no data for 1." in banner.text(), 20, "a second of outage")
        assert banner.text().startswith("Upper-arm sensor: no data for 1."), banner.text()
        assert "arm shown where last tracked" in banner.text()
        assert view.mark_codes == (Validity.COASTING, Validity.COASTING)
        # The plots go on with the forearm's time: the stretch without poses is shaded.
        await asyncio.sleep(0.3)

        def shaded_to_now() -> bool:
            a, b, k = window.plots.shown_spans[-1]
            return k == Validity.COASTING and abs(b) <= 0.2 and b - a > 1.0

        await wait_for(shaded_to_now, 5, "the outage shaded up to now")
        assert stripe_pixels(screenshot("upper_outage")) > 100

        outage.silent = set()
        await wait_for(
            lambda: banner.isHidden() and view.mark_codes == (0, 0), 60, "the upper arm back"
        )
        # Once the outage has scrolled out of the plots' window, nothing is shaded.
        await wait_for(lambda: plotted_spans() == [], 30, "the shading to scroll out")
        assert stripe_pixels(screenshot("measured_again")) < 20
        await window.disconnect_sensors()

    loop.run_until_complete(asyncio.wait_for(scenario(), 240))
