"""The kernels' compile wrapper falls back to no caching where numba cannot cache."""

from __future__ import annotations

from typing import Any

from threedarm_gui.storage._jit import jit


def test_function_without_source_file_still_compiles() -> None:
    scope: dict[str, Any] = {}
    exec("def add_one(x):\n    return x + 1\n", scope)  # no file: numba has no cache locator
    assert jit(scope["add_one"])(41) == 42
