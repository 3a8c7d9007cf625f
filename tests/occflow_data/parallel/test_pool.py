"""parallel.pool: chunking and the worker start method."""

from __future__ import annotations

import multiprocessing

from occflow_data.parallel import chunked, worker_context


def test_chunked_keeps_order_and_the_short_tail():
    assert list(chunked(range(7), 3)) == [[0, 1, 2], [3, 4, 5], [6]]
    assert list(chunked(iter([]), 2)) == []
    assert list(chunked("ab", 2)) == [["a", "b"]]


def test_worker_context_never_forks():
    want = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    assert worker_context().get_start_method() == want
