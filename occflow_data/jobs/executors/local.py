"""LocalExecutor: spawned worker processes, or inline in this process with one worker."""

from __future__ import annotations

import multiprocessing
import queue
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any


class LocalExecutor:
    """Run `fn` in `workers` spawned processes; `workers=1` runs inline in this process.

    Args:
        workers: number of worker processes (>= 1).
    """

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._manager = None

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """Yield fn(item) for every item in completion order (input order when inline)."""
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield fn(item)
            return
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)), mp_context=ctx)
        pending: set[Future] = set()
        try:
            pending = {pool.submit(fn, item) for item in items}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=True, cancel_futures=True)

    def progress_queue(self) -> Any:
        """A queue tasks may `put` progress messages into and the driver `get`s from (picklable into workers)."""
        if self.workers == 1:
            return queue.SimpleQueue()
        if self._manager is None:
            self._manager = multiprocessing.get_context("spawn").Manager()
        return self._manager.Queue()

    def close(self) -> None:
        """Stop the progress-queue manager, if one was started."""
        if self._manager is not None:
            self._manager.shutdown()
            self._manager = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
