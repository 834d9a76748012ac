"""``threedarm batch --jobs N`` on N cores: its workers parse each file in one thread and
use no second thread for the angles and metrics (two per worker would only compete for the
cores the pool already fills)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from threedarm_gui.core import second_thread
from threedarm_gui.exports import batch
from threedarm_gui.storage import session_reader


@pytest.fixture
def restore() -> Iterator[None]:
    saved = session_reader.parallel_parse, second_thread.enabled
    yield
    session_reader.parallel_parse, second_thread.enabled = saved


def test_a_large_body_is_split_unless_the_worker_turned_it_off(restore: None) -> None:
    body = b"x,1\n" * (session_reader.PARALLEL_MIN_BYTES // 4 + 10)
    if (os.cpu_count() or 1) >= 2:
        assert session_reader._split_point(body, 0) is not None
        assert second_thread.allowed()
    batch._one_reader_thread()  # the pool's worker initializer
    assert session_reader._split_point(body, 0) is None
    assert not second_thread.allowed()
