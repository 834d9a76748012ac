"""Fixtures of the BLE tests: a mocked BlueZ on a private D-Bus."""

from __future__ import annotations

import fcntl
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from .mock_bluez import MockBluez, missing_requirements


@pytest.fixture
def bluez(tmp_path: Path) -> Iterator[MockBluez]:
    """A private system bus with the mocked BlueZ (skips when dbus-daemon/dbusmock lack)."""
    reason = missing_requirements()
    if reason:
        pytest.skip(reason)
    # One mocked BlueZ at a time across the suite's worker processes: these tests check
    # time stamps to a sample period, and two recorders with their buses and mocks at once
    # starve each other on a small machine (a 49 ms stall was seen with two workers).
    with open(Path(tempfile.gettempdir()) / "threedarm-tests-bluez.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        mock = MockBluez(tmp_path)
        try:
            yield mock
        finally:
            mock.close()
