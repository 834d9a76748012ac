"""Sensors ▸ "Sensor error calibration…" in the running app: the live tracker sees the
corrected readings, the recording keeps the raw ones and carries the calibration in its
sidecar (which ``threedarm process`` and replay then apply); a calibration chosen while
sensors stream waits for the next connection; a bad file is named and changes nothing."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import numpy as np

from tests.qt_support import wait_for
from threedarm_gui.core.imu_calibration import ImuCalibration
from threedarm_gui.storage import read_session
from threedarm_gui.storage.imu_calibration_file import write_imu_calibration
from threedarm_gui.ui.imu_calibration_menu import ImuCalibrationMenu

ACC = np.array([[1.02, 0.01, 0.0], [0.01, 0.98, -0.01], [0.0, -0.01, 1.01]])
GYR = np.array([[1.03, 0.0, 0.01], [0.0, 0.97, 0.0], [-0.01, 0.0, 1.0]])
BIAS = np.array([0.3, -0.2, 0.1])


def cal_file(folder: Path) -> Path:
    c = ImuCalibration(ACC, BIAS, GYR, 16, 0.001, 0.2)
    path = folder / "imu.json"
    write_imu_calibration(path, {"upper": c, "lower": c}, source="poses.csv")
    return path


def test_the_live_tracker_sees_corrected_readings_and_the_recording_raw_ones(
    window: Any, loop: Any, tmp_path: Path
) -> None:
    w = window
    msgs: list[str] = []
    errs: list[str] = []
    menu = ImuCalibrationMenu(w.live, msgs.append, errs.append, w)
    assert menu.load(cal_file(tmp_path)) and not errs
    assert set(w.live.imu_calibration) == {"upper", "lower"}  # not connected: at once
    rec = w.live.recorder

    t0: list[float] = []

    async def scenario() -> Path:
        await w.connect_simulated("free")
        await wait_for(lambda: w.live.worker.phase == "tracking", 60, "tracking")
        w.toggle_recording()
        await wait_for(lambda: rec.last_t_s > 1.0, 30, "recording")
        t0.append(float(rec.t0_s))
        path = Path(rec.path)
        w.toggle_recording()
        ring = w.live.worker.raw["upper"]
        await wait_for(
            lambda: len(ring) > 0 and ring.latest(1)[0, 0] > t0[0] + 1.0, 60, "the worker"
        )
        return path

    path = loop.run_until_complete(asyncio.wait_for(scenario(), 120))
    meta = json.loads(path.with_suffix(".json").read_text("utf-8"))
    assert np.allclose(meta["imu_calibration"]["upper"]["acc_matrix"], ACC)
    # The file: raw readings. The worker's ring: what the tracker got, corrected.
    raw = read_session(path).streams["upper"]
    seen = w.live.worker.raw["upper"].latest()
    j = np.clip(np.searchsorted(seen[:, 0], raw.t + t0[0]), 0, len(seen) - 1)
    same = np.abs(seen[j, 0] - (raw.t + t0[0])) < 1e-5
    hits = list(zip(np.flatnonzero(same), j[same], strict=True))
    assert len(hits) > 20, "no common samples"
    for i, j in hits[:: max(1, len(hits) // 20)]:
        np.testing.assert_allclose(seen[j, 1:4], ACC @ (raw.acc[i] - BIAS), atol=2e-5)
        np.testing.assert_allclose(seen[j, 4:7], GYR @ raw.gyr[i], atol=2e-5)
        np.testing.assert_allclose(seen[j, 7:10], raw.mag[i], atol=2e-5)


def test_chosen_while_streaming_it_waits_for_the_next_connection(
    window: Any, loop: Any, tmp_path: Path
) -> None:
    w = window
    msgs: list[str] = []
    menu = ImuCalibrationMenu(w.live, msgs.append, msgs.append, w)

    async def connect() -> None:
        await w.connect_simulated("free")
        await wait_for(lambda: w.live.connected, 30, "connected")

    loop.run_until_complete(connect())
    assert menu.load(cal_file(tmp_path))
    assert w.live.imu_calibration == {} and "next connection" in msgs[-1]
    w.live.before_connect = menu.apply_pending
    loop.run_until_complete(connect())
    assert set(w.live.imu_calibration) == {"upper", "lower"}


def test_a_bad_file_is_named_and_changes_nothing(window: Any, tmp_path: Path) -> None:
    errs: list[str] = []
    menu = ImuCalibrationMenu(window.live, errs.append, errs.append, window)
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    assert not menu.load(bad)
    assert "bad.json" in errs[-1] and window.live.imu_calibration == {}
