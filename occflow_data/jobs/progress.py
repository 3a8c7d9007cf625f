"""Progress of a rasterize job: tasks send (task, scenes_done) messages; the driver shows files, scenes and scenes/s."""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm


@dataclass(frozen=True)
class QueueReporter:
    """Picklable reporter a task calls with its running scene count; puts (task, count) into a queue."""

    queue: Any
    task: str

    def __call__(self, scenes_done: int) -> None:
        self.queue.put((self.task, scenes_done))


class JobProgress:
    """A tqdm bar over input files with a scenes counter and scenes/s, fed by task messages and completions.

    Args:
        total_files: number of input files (tasks) of the job, including ones already done.
        done_files: files already complete before this run.
        progress_queue: queue of (task, scenes_done) messages, drained by a background thread; None = updates only
            on completion.
        enabled: False shows nothing (counts are still kept).
    """

    def __init__(self, total_files: int, done_files: int = 0, progress_queue: Any | None = None, enabled: bool = True):
        self._scenes: dict[str, int] = {}
        self._lock = threading.Lock()
        self._start = time.monotonic()
        self._bar = tqdm(total=total_files, initial=done_files, unit="file", disable=not enabled, dynamic_ncols=True)
        self._log_redirect = logging_redirect_tqdm() if enabled else None  # log lines print above the bar
        if self._log_redirect is not None:
            self._log_redirect.__enter__()
        self._queue = progress_queue
        self._stop = threading.Event()
        self._thread = None
        if progress_queue is not None:
            self._thread = threading.Thread(target=self._drain, name="rasterize-progress", daemon=True)
            self._thread.start()

    @property
    def scenes(self) -> int:
        """Scenes read so far in this run (rasterized or rejected)."""
        with self._lock:
            return sum(self._scenes.values())

    def _set(self, task: str, scenes_done: int) -> None:
        with self._lock:
            # Messages may arrive after the task's completion update: counts only grow.
            self._scenes[task] = max(self._scenes.get(task, 0), scenes_done)
        self._refresh()

    def _refresh(self) -> None:
        n = self.scenes
        rate = n / max(time.monotonic() - self._start, 1e-9)
        self._bar.set_postfix_str(f"{n} scenes, {rate:.2f} scenes/s", refresh=True)

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                task, n = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, BrokenPipeError):  # the queue's manager went away
                return
            self._set(task, n)

    def task_done(self, task: str, scenes: int) -> None:
        """Count one finished file and its final number of scenes."""
        self._set(task, scenes)
        self._bar.update(1)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self._refresh()
        self._bar.close()
        if self._log_redirect is not None:
            self._log_redirect.__exit__(None, None, None)
            self._log_redirect = None

    def __enter__(self) -> JobProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
