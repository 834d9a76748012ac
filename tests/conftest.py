"""Suite-wide rule: a test may skip on a user's machine (no ../shared data, no OpenGL, no
dbus-daemon), but in CI (``CI=true``), where everything it needs is installed, a skip is a
failure — so a green CI means every test really ran."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

from threedarm_gui.blas_threads import one_blas_thread

# One BLAS thread per test process, as the app's entry points set it: with one pytest-xdist
# worker per core, OpenBLAS's own threads spinning in one worker's fits starved the other
# worker's event loop (a live test saw its simulated sensors fall silent for 1.7 s).
one_blas_thread()

import pytest  # noqa: E402

pytest_plugins = ["pytester"]  # tests/test_ci_skips.py runs the rule below on a tiny suite


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()  # type: ignore[attr-defined]
    if os.environ.get("CI") == "true" and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped in CI, where it must run: {reason}"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # The longest test first: with the suite spread over the cores (pytest-xdist, work
    # stealing) it then runs beside the others instead of last and alone.
    items.sort(key=lambda item: item.get_closest_marker("packaging") is None)


def pytest_collection_finish(session: pytest.Session) -> None:
    # In one process, the packaging test's PyInstaller build runs beside the rest of the
    # suite. Under pytest-xdist every worker collects everything, so there the test starts
    # the build itself when its worker reaches it (first, see above).
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    if any(item.get_closest_marker("packaging") for item in session.items):
        from tests import packaging_build

        packaging_build.start()


def pytest_sessionfinish(session: pytest.Session) -> None:
    from tests import packaging_build

    packaging_build.stop()


@pytest.fixture(scope="session")
def reps_session(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``s.csv`` + sidecar: a simulated session with known repetitions in two marked tasks
    (``tests/reps_session.py``), written once per run for the angle, CLI and report tests."""
    from tests.reps_session import make_reps_session

    return make_reps_session(tmp_path_factory)
