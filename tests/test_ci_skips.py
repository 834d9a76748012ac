"""The suite's CI rule itself (``tests/conftest.py``): with ``CI=true`` a skipped test is
reported as a failure, so the environment-dependent skips (no OpenGL, no dbus-daemon, no
PyInstaller, no ../shared data) cannot pass CI unnoticed; elsewhere they stay skips."""

from __future__ import annotations

from pathlib import Path

import pytest

HOOK = (Path(__file__).parent / "conftest.py").read_text(encoding="utf-8")
TESTS = """
import pytest

def test_needs_something_absent():
    pytest.skip("the thing is absent")

@pytest.mark.xfail(reason="known")
def test_expected_to_fail():
    assert False

def test_fine():
    pass
"""


@pytest.mark.parametrize("ci", ["true", None])
def test_a_skip_fails_in_ci_and_stays_a_skip_elsewhere(
    pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch, ci: str | None
) -> None:
    pytester.makeconftest(HOOK)  # the real hook, not a copy of its logic
    pytester.makepyfile(test_env=TESTS)
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    result = pytester.runpytest("-p", "no:xvfb", "-p", "no:cacheprovider")
    if ci == "true":
        result.assert_outcomes(passed=1, failed=1, xfailed=1)
        result.stdout.fnmatch_lines(["*skipped in CI, where it must run*the thing is absent*"])
    else:
        result.assert_outcomes(passed=1, skipped=1, xfailed=1)
