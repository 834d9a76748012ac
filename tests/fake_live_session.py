"""Stand-ins for the live session that the live refinements and the calibration state
talk to: listeners fed by hand, a recorder that does not record, the tracker's calibration
updates collected."""

from __future__ import annotations

from typing import Any

from threedarm_gui.core.samples import ImuSample


class FakeSession:
    """What :class:`~threedarm_gui.ui.elbow_refinement_live.LiveElbowRefinement` needs."""

    def __init__(self, imu_calibration: dict[str, Any] | None = None) -> None:
        self.listeners: list[Any] = []
        self.imu_calibration = imu_calibration or {}

    def add_listener(self, f: Any) -> None:
        self.listeners.append(f)

    def remove_listener(self, f: Any) -> None:
        self.listeners.remove(f)

    def send(self, samples: list[ImuSample]) -> None:
        for s in samples:
            for f in self.listeners:
                f(s)


class _Signal:
    def connect(self, f: Any) -> None:
        pass


class _Recorder:
    recording = False


class _Worker:
    calibrated = _Signal()


class FakeLive(FakeSession):
    """What :class:`~threedarm_gui.ui.calibration_state.CalibrationState` needs; the
    calibrations handed to the running tracker are in :attr:`updates`."""

    recorder = _Recorder()
    worker = _Worker()

    def __init__(self) -> None:
        super().__init__()
        self.updates: list[Any] = []
        self.factories: list[Any] = []

    def set_tracker_factory(self, factory: Any) -> None:
        self.factories.append(factory)

    def update_calibration(self, calibration: Any, factory: Any) -> None:
        self.updates.append(calibration)


def run_on_datasheet_sensors(
    window: Any, loop: Any, monkeypatch: Any, until: Any, what: str, timeout_s: float
) -> None:
    """Connect the main window ``window`` to simulated sensors with MPU-9250 datasheet
    errors moving freely after the still pose, until ``until()`` holds (at most
    ``timeout_s`` s, then a failure naming ``what``), then disconnect."""
    import asyncio

    from tests.qt_support import wait_for
    from threedarm_gui.sim import Realism
    from threedarm_gui.ui.device_policy import DevicePolicy

    made = DevicePolicy.new_sim_arm

    def with_datasheet_errors(self: DevicePolicy, movement: str = "free") -> Any:
        arm = made(self, movement)
        arm.act(movement, still_s=self.still_s, realism=Realism(("imu",)))
        return arm

    monkeypatch.setattr(DevicePolicy, "new_sim_arm", with_datasheet_errors)

    async def go() -> None:
        await window.connect_simulated("free")
        await wait_for(until, timeout_s, what)

    try:
        loop.run_until_complete(asyncio.wait_for(go(), timeout_s + 30))
    finally:
        loop.run_until_complete(window.disconnect_sensors())
