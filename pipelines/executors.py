"""Executors that run one plain picklable `fn(item)` over a list of items and yield results as they complete.

`LocalExecutor` uses spawned processes (or runs inline with one worker); `RayExecutor` uses Ray tasks (optional
extra, imported lazily). Both are context managers; leaving the context releases workers. A consumer that stops
iterating early (e.g. after a failure in strict mode) gets pending items cancelled; items already running finish.
"""

from __future__ import annotations

import logging
import multiprocessing
import queue
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

log = logging.getLogger(__name__)

EXECUTORS = ("local", "ray")


class Executor(Protocol):
    """What the rasterize driver needs from an executor."""

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]: ...

    def progress_queue(self) -> Any | None: ...

    def close(self) -> None: ...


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

    def __enter__(self) -> "LocalExecutor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _apply(fn: Callable[[Any], Any], item: Any) -> Any:
    """fn(item); the one function Ray remotes, so `fn` may be any picklable callable (builtins, partials)."""
    return fn(item)


def _import_ray():
    try:
        import ray
    except ModuleNotFoundError as e:
        raise RuntimeError(
            "the ray executor needs Ray, which is not installed; install the optional extra: pip install 'occflow[ray]'"
        ) from e
    return ray


class RayExecutor:
    """Run `fn` as Ray tasks (one CPU each) on a cluster at `address`, or on a local instance started here.

    Args:
        address: "HOST:PORT" of a running Ray head (or "auto"); None starts a local instance for this executor.
        num_cpus: CPUs of the local instance when `address` is None (ignored when connecting to a cluster).

    A head with token authentication (Ray enables it when ~/.ray/auth_token exists) needs RAY_AUTH_MODE=token
    (and RAY_AUTH_TOKEN_PATH if the token lives elsewhere) in this process's environment: Ray does not turn it
    on by itself for an explicit address.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        self.address = address
        self.num_cpus = num_cpus
        self._ray = _import_ray()
        self._started_here = False

    def _ensure_init(self) -> None:
        ray = self._ray
        if ray.is_initialized():
            return
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if self.address is None:
            kwargs["num_cpus"] = self.num_cpus
        else:
            kwargs["address"] = self.address
        log.info("connecting to Ray at %s", self.address or "a new local instance")
        ray.init(**kwargs)
        self._started_here = True

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """Yield fn(item) for every item in completion order; results should be small (they travel by object store)."""
        items = list(items)
        if not items:
            return
        self._ensure_init()
        ray = self._ray
        remote_apply = ray.remote(num_cpus=1, max_retries=0)(_apply)
        fn_ref = ray.put(fn)
        pending = [remote_apply.remote(fn_ref, item) for item in items]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            for ref in pending:
                ray.cancel(ref)

    def progress_queue(self) -> None:
        """None: with Ray, progress is counted per completed task (a queue actor would cost a worker)."""
        return None

    def close(self) -> None:
        """Disconnect from (or stop) the Ray instance this executor initialized."""
        if self._started_here and self._ray.is_initialized():
            self._ray.shutdown()
        self._started_here = False

    def __enter__(self) -> "RayExecutor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_executor(kind: str, workers: int = 1, address: str | None = None) -> LocalExecutor | RayExecutor:
    """The executor named `kind` ("local" or "ray") with `workers` processes / local Ray CPUs."""
    if kind == "local":
        if address is not None:
            raise ValueError("--address is only for the ray executor")
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(address=address, num_cpus=workers)
    raise ValueError(f"unknown executor {kind!r}; choose one of {EXECUTORS}")
