"""LocalExecutor / make_executor on real worker processes; RayExecutor's import error (Ray runs in test_ray.py)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from occflow_data.jobs.executors import LocalExecutor, RayExecutor, make_executor

HERE = Path(__file__).resolve().parent


@pytest.fixture
def workers_module():
    """occflow_testing.workers: importable in worker processes too (they get sys.path, tests/ included)."""
    from occflow_testing import workers

    return workers


def test_inline_runs_in_this_process_in_order(workers_module):
    with LocalExecutor(1) as ex:
        out = list(ex.map(workers_module.pid_and_square, [3, 1, 2]))
    assert out == [(os.getpid(), 9), (os.getpid(), 1), (os.getpid(), 4)]


def test_processes_run_elsewhere_and_yield_in_completion_order(workers_module):
    with LocalExecutor(2) as ex:
        pids = {pid for pid, _ in ex.map(workers_module.pid_and_square, [1, 2])}
        assert os.getpid() not in pids
        # the slow first item finishes after the fast second one
        order = list(ex.map(workers_module.sleep_then_echo, [(1.5, 0), (0.0, 1)]))
    assert order == [1, 0]


@pytest.mark.parametrize("workers", [1, 2])
def test_task_exception_propagates(workers_module, workers):
    with LocalExecutor(workers) as ex, pytest.raises(ValueError, match="item 3 is bad"):
        list(ex.map(workers_module.fail_on_three, [1, 3]))


def test_stopping_early_cancels_pending_items(workers_module, tmp_path):
    items = [(str(tmp_path / f"{i}.done"), 0.4) for i in range(8)]
    with LocalExecutor(2) as ex:
        results = ex.map(workers_module.touch_after, items)
        first = next(results)
        results.close()
    done = sorted(p.name for p in tmp_path.iterdir())
    assert Path(first).name in done
    assert 1 <= len(done) < len(items)


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_queue_carries_messages_from_tasks(workers_module, workers):
    with LocalExecutor(workers) as ex:
        q = ex.progress_queue()
        assert list(ex.map(workers_module.put_progress, [(q, 3)])) == [3]
        # two items so that workers=2 really ships the queue to another process
        assert sorted(ex.map(workers_module.put_progress, [(q, 2), (q, 1)])) == [1, 2]
        got = [q.get(timeout=5) for _ in range(6)]
    assert sorted(n for _, n in got) == [1, 1, 1, 2, 2, 3]


def test_empty_item_list_yields_nothing(workers_module):
    assert list(LocalExecutor(2).map(workers_module.pid_and_square, [])) == []


def test_bad_arguments():
    with pytest.raises(ValueError, match="workers must be >= 1"):
        LocalExecutor(0)
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        make_executor("dask")
    with pytest.raises(ValueError, match="only for the ray executor"):
        make_executor("local", address="127.0.0.1:6379")
    assert isinstance(make_executor("local", workers=3), LocalExecutor)


def test_ray_missing_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail as if it were not installed
    with pytest.raises(RuntimeError, match=r"pip install 'occflow\[ray\]'"):
        RayExecutor()
