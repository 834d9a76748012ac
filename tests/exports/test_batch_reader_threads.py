"""``threedarm batch --jobs N`` on N cores: its workers parse each file in one thread (two
per worker would only compete for the cores the pool already fills)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from threedarm_gui.exports import batch
from threedarm_gui.storage import session_reader


@pytest.fixture
def restore() -> Iterator[None]:
    saved = session_reader.parallel_parse
    yield
    session_reader.parallel_parse = saved


def test_a_large_body_is_split_unless_the_worker_turned_it_off(restore: None) -> None:
    body = b"x,1\n" * (session_reader.PARALLEL_MIN_BYTES // 4 + 10)
    if (os.cpu_count() or 1) >= 2:
        assert session_reader._split_point(body, 0) is not None
    batch._one_reader_thread()  # the pool's worker initializer
    assert session_reader._split_point(body, 0) is None
