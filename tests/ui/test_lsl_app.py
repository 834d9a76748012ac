"""The app's "Stream to LSL" end to end: the main window on two simulated 100 Hz sensors in
real time, a pylsl inlet in this test. Functional checks only (the latency figures are
``benchmarks/bench_lsl.py``'s): the MoCap description, ≥ 99.9 % of the poses received and in
order, timestamps within 10 ms of the samples' true times on the LSL clock."""

from __future__ import annotations

import asyncio
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.qt_support import live_main_window
from tests.ui.lsl_app_run import run_app_stream

STILL_S = 3.0


@pytest.fixture
def realtime_window(qtbot: Any, loop: Any, tmp_path: Path) -> Iterator[Any]:
    """The main window with simulated sensors at real speed (timestamps are checked
    against the simulated clock)."""
    yield from live_main_window(qtbot, loop, tmp_path, time_scale=1.0, still_s=STILL_S)


@pytest.mark.slow  # a still pose and a few seconds of tracking, in real time
def test_the_app_streams_every_pose_on_the_sample_clock(realtime_window: Any, loop: Any) -> None:
    run = loop.run_until_complete(asyncio.wait_for(run_app_stream(realtime_window, 6.0), 120))
    root = ET.fromstring(run.meta_xml)
    assert root.findtext("type") == "MoCap"
    assert float(root.findtext("desc/acquisition/compensated_lag")) > 0
    assert root.findtext("desc/channels/channel/type") == "PositionX"
    assert run.expected >= 500, run.expected  # about 6 s at 100 Hz
    assert run.lost_matches == 0, (
        "every received sample is one the app pushed",
        run.extra["unmatched"],
    )
    assert run.received >= 0.999 * run.expected, (run.received, run.expected)
    assert run.in_order >= 0.999
    err_ms = np.abs(run.stamp_error_s) * 1000.0
    print(
        f"\napp → inlet: {run.received}/{run.expected} poses, |timestamp − sample time| "
        f"max {err_ms.max():.2f} ms; sample-to-outlet p50 "
        f"{np.median(run.to_outlet_s) * 1000:.1f} ms; held poses received after the flush: "
        f"{run.extra['held_received']}"
    )
    assert err_ms.max() < 10.0
    assert np.all(run.to_outlet_s >= 0)  # pushed after the samples arrived: measured right
