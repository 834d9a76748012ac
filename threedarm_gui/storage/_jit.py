"""A typed wrapper around ``numba.njit`` for the storage kernels.

``cache=True`` keeps the compiled kernels on disk (beside the module, or in numba's user
cache when that is read-only), so only the first run after an install pays the compile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def jit(func: F) -> F:
    """Compile ``func`` in nopython mode with an on-disk cache; keeps its type for mypy."""
    return cast(F, numba.njit(cache=True, nogil=True)(func))
