"""Executors that run one plain picklable `fn(item)` over a list of items and yield results as they complete.

`LocalExecutor` uses worker processes (or runs inline with one worker); `RayExecutor` uses Ray tasks (optional
extra, imported lazily). Both are context managers; leaving the context releases workers. A consumer that stops
iterating early (e.g. after a failure in strict mode) gets pending items cancelled; items already running finish.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from .local import LocalExecutor
from .ray import RayExecutor

EXECUTORS = ("local", "ray")


class Executor(Protocol):
    """What the rasterize driver needs from an executor."""

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]: ...

    def progress_queue(self) -> Any | None: ...

    def close(self) -> None: ...


def make_executor(kind: str, workers: int = 1, address: str | None = None) -> LocalExecutor | RayExecutor:
    """The executor named `kind` ("local" or "ray") with `workers` processes / local Ray CPUs."""
    if kind == "local":
        if address is not None:
            raise ValueError("--address is only for the ray executor")
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(address=address, num_cpus=workers)
    raise ValueError(f"unknown executor {kind!r}; choose one of {EXECUTORS}")


__all__ = ["EXECUTORS", "Executor", "LocalExecutor", "RayExecutor", "make_executor"]
