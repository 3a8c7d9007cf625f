"""Worker processes for data-parallel work: the start method, the chunks handed to them, and the one loop that
keeps a bounded number of items in flight and hands results back as they finish."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from itertools import islice
from multiprocessing.context import BaseContext
from typing import Any, TypeVar

from .lifetime import child_start, run_in_child, stop_processes, stopping

T = TypeVar("T")
R = TypeVar("R")


def worker_context() -> BaseContext:
    """forkserver where there is one (cheap starts, no inherited state), else spawn; never fork (threads, cv2)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def chunked(items: Iterable, size: int) -> Iterator[list]:
    """`items` in consecutive lists of `size` (the last may be shorter)."""
    chunk: list = []
    for it in items:
        chunk.append(it)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def map_completed(fn: Callable[[T], R], items: Iterable[T], workers: int, *, in_flight: int | None = None,
                  initializer: Callable[..., Any] | None = None,
                  initargs: tuple = ()) -> Iterator[tuple[int, T, R]]:
    """(index, item, fn(item)) of every item, in the order the `workers` processes finish them.

    An item is taken from `items` only when fewer than `in_flight` (default: 2 per worker) are submitted and not yet
    handed back, so a lazy `items` prepares each one (e.g. writes its shared memory) just before it is sent, and a
    caller may free an item's resources when its result arrives. An exception raised by `fn` is raised here as it
    was raised; then, or when the caller stops early (`close()`), the items not yet queued to a worker are cancelled
    and the pool is shut down (running and queued items finish first). Items finished together come back in index order.

    The workers end with this process (`lifetime.child_start`): when a stop signal or Ctrl-C interrupts the loop
    (`lifetime.Terminated`, KeyboardInterrupt), they are stopped at once (running items unwind and remove their
    temporaries) and gone when this returns; a SIGKILL of this process ends them within moments.
    """
    in_flight = 2 * workers if in_flight is None else in_flight
    if workers < 1 or in_flight < 1:
        raise ValueError(f"workers and in_flight must be >= 1, got {workers} and {in_flight}")
    source = enumerate(items)
    pool = ProcessPoolExecutor(workers, mp_context=worker_context(), initializer=child_start,
                               initargs=(os.getpid(), initializer, initargs))
    pending: dict[Future, tuple[int, T]] = {}
    interrupted = False
    try:
        while True:
            for i, item in islice(source, in_flight - len(pending)):
                pending[pool.submit(run_in_child, fn, item)] = (i, item)
            if not pending:
                return
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for i, item, fut in sorted((*pending.pop(fut), fut) for fut in finished):
                yield i, item, fut.result()
    except BaseException as e:
        interrupted = not isinstance(e, (Exception, GeneratorExit))  # Ctrl-C, a stop signal, SystemExit
        raise
    finally:
        if interrupted or stopping():
            stop_processes(list((getattr(pool, "_processes", None) or {}).values()))
        pool.shutdown(wait=True, cancel_futures=True)


def in_order(indexed: Iterable[tuple[int, T]]) -> Iterator[T]:
    """The values of (index, value) pairs that arrive in any order, in index order 0, 1, 2, ... (each held until
    those before it have come)."""
    held: dict[int, T] = {}
    nxt = 0
    for i, value in indexed:
        held[i] = value
        while nxt in held:
            yield held.pop(nxt)
            nxt += 1
    if held:
        raise ValueError(f"index {nxt} never came, but {min(held)} did")


def start_manager() -> Any:
    """A started multiprocessing SyncManager (its queues are picklable into workers) whose server process ends with
    this one, like the pools' workers."""
    from multiprocessing.managers import SyncManager

    manager = SyncManager(ctx=worker_context())
    manager.start(child_start, (os.getpid(),))
    return manager
