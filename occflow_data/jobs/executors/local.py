"""LocalExecutor: worker processes (forkserver where there is one, else spawn), or inline with one worker."""

from __future__ import annotations

import queue
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing
from typing import Any

from ...parallel import map_completed, start_manager


class LocalExecutor:
    """Run `fn` in `workers` processes started by `parallel.worker_context()`; `workers=1` runs inline here.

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
        with closing(map_completed(fn, items, min(self.workers, len(items)))) as done:
            for _, _, result in done:
                yield result

    def progress_queue(self) -> Any:
        """A queue tasks may `put` progress messages into and the driver `get`s from (picklable into workers)."""
        if self.workers == 1:
            return queue.SimpleQueue()
        if self._manager is None:
            self._manager = start_manager()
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
