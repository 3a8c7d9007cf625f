"""parallel.pool: chunking, the worker start method, and map_completed / in_order on real worker processes."""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

import pytest
from occflow_testing import workers as w

from occflow_data.parallel import chunked, in_order, map_completed, worker_context


def test_chunked_keeps_order_and_the_short_tail():
    assert list(chunked(range(7), 3)) == [[0, 1, 2], [3, 4, 5], [6]]
    assert list(chunked(iter([]), 2)) == []
    assert list(chunked("ab", 2)) == [["a", "b"]]


def test_worker_context_never_forks():
    want = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    assert worker_context().get_start_method() == want


def test_results_come_in_completion_order_with_their_index_and_item():
    items = [(1.5, 10), (0.0, 11), (0.0, 12)]
    out = list(map_completed(w.sleep_then_echo, iter(items), workers=2))
    assert out[-1] == (0, (1.5, 10), 10)  # the slow first item finishes last
    assert sorted(out) == [(0, (1.5, 10), 10), (1, (0.0, 11), 11), (2, (0.0, 12), 12)]
    assert list(in_order((i, r) for i, _, r in out)) == [10, 11, 12]


def test_runs_in_other_processes_set_up_by_the_initializer():
    out = list(map_completed(w.tagged, range(4), workers=2, initializer=w.set_tag, initargs=("ready",)))
    assert sorted(r for _, _, r in out) == [("ready", 0), ("ready", 1), ("ready", 2), ("ready", 3)]
    pids = {pid for _, _, (pid, _) in map_completed(w.pid_and_square, [1, 2], workers=2)}
    assert os.getpid() not in pids


def test_items_are_pulled_only_when_a_slot_is_free():
    pulled: list[int] = []

    def items():
        for i in range(10):
            pulled.append(i)
            yield (0.05, i)

    seen_at = []  # how many items had been pulled when each result arrived
    for _ in map_completed(w.sleep_then_echo, items(), workers=2, in_flight=3):
        seen_at.append(len(pulled))
    assert len(seen_at) == 10 and pulled == list(range(10))
    assert seen_at[0] == 3  # the first slots filled, nothing beyond them
    assert all(n <= k + 3 for k, n in enumerate(seen_at))  # never more than 3 handed out and not yet back


def test_a_worker_error_is_raised_as_is_and_cancels_the_rest(tmp_path: Path):
    before = set(multiprocessing.active_children())
    pulled: list[int] = []

    def items():
        for i in range(10):
            pulled.append(i)
            yield (str(tmp_path / f"{i}.done"), 0.5, i == 0)

    with pytest.raises(ValueError, match=r"^0\.done failed on purpose$"):
        for _ in map_completed(w.touch_or_fail, items(), workers=1, in_flight=6):
            pass
    assert pulled == [0, 1, 2, 3, 4, 5]  # nothing was taken after the error
    assert set(multiprocessing.active_children()) == before  # the pool is shut down (its workers joined)
    ran = {p.name for p in tmp_path.iterdir()}
    time.sleep(0.5)
    assert {p.name for p in tmp_path.iterdir()} == ran  # and nothing runs on after it
    # the worker had item 1 and its queue (one per worker, plus one) items 2 and 3; the others were cancelled
    assert ran <= {"1.done", "2.done", "3.done"}


def test_stopping_early_cancels_items_not_started(tmp_path: Path):
    items = [(str(tmp_path / f"{i}.done"), 0.3, False) for i in range(8)]
    results = map_completed(w.touch_or_fail, items, workers=2)
    first = next(results)
    results.close()
    done = {p.name for p in tmp_path.iterdir()}
    assert Path(first[2]).name in done and 1 <= len(done) < 8


def test_bad_arguments():
    with pytest.raises(ValueError, match="workers and in_flight must be >= 1, got 0"):
        list(map_completed(w.pid_and_square, [1], workers=0))
    with pytest.raises(ValueError, match="got 2 and 0"):
        list(map_completed(w.pid_and_square, [1], workers=2, in_flight=0))


def test_in_order_holds_each_value_until_its_turn():
    arrived: list[int] = []

    def indexed():
        for i, v in [(2, "c"), (0, "a"), (1, "b"), (3, "d")]:
            arrived.append(i)
            yield i, v

    out = []
    for v in in_order(indexed()):
        out.append((v, list(arrived)))
    assert out == [("a", [2, 0]), ("b", [2, 0, 1]), ("c", [2, 0, 1]), ("d", [2, 0, 1, 3])]
    assert list(in_order([])) == []
    with pytest.raises(ValueError, match="index 1 never came, but 2 did"):
        list(in_order([(0, "a"), (2, "c")]))
