"""Worker processes for data-parallel work: the start method, the chunks handed to them, and the one loop that
keeps a bounded number of items in flight and hands results back as they finish."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from itertools import islice
from multiprocessing.context import BaseContext
from typing import Any, TypeVar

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
    """
    in_flight = 2 * workers if in_flight is None else in_flight
    if workers < 1 or in_flight < 1:
        raise ValueError(f"workers and in_flight must be >= 1, got {workers} and {in_flight}")
    source = enumerate(items)
    pool = ProcessPoolExecutor(workers, mp_context=worker_context(), initializer=initializer, initargs=initargs)
    pending: dict[Future, tuple[int, T]] = {}
    try:
        while True:
            for i, item in islice(source, in_flight - len(pending)):
                pending[pool.submit(fn, item)] = (i, item)
            if not pending:
                return
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for i, item, fut in sorted((*pending.pop(fut), fut) for fut in finished):
                yield i, item, fut.result()
    finally:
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
