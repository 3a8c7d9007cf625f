"""RayExecutor: Ray tasks on a cluster or on a local instance (the optional `ray` extra, imported lazily)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ...parallel.lifetime import GRACE_S, keeping_stop_signals, shielded, stopping
from ...parallel.reaper import start_reaper

log = logging.getLogger(__name__)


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
        self._reaper = None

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
        with keeping_stop_signals():  # Ray's driver would abort on SIGTERM, skipping the cleanup that cancels tasks
            ray.init(**kwargs)
        self._started_here = True
        if self.address is None:  # a local instance is ours: it ends with this process, even one killed outright
            self._reaper = start_reaper(self._local_processes())

    def _local_processes(self) -> list[int]:
        """The pids of the processes of the local Ray instance this executor started (its head's node)."""
        try:
            node = self._ray._private.worker._global_node
            return [proc.pid for _, proc in node.live_processes()]
        except Exception:  # a Ray that keeps them elsewhere: no reaper, Ray's own shutdown only
            log.debug("no process list of the local Ray instance", exc_info=True)
            return []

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
        interrupted = False
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        except BaseException as e:
            interrupted = not isinstance(e, (Exception, GeneratorExit))  # Ctrl-C, a stop signal
            raise
        finally:
            if interrupted or stopping():
                self._stop(pending)
            else:
                for ref in pending:  # only the tasks not started yet; running ones finish and keep their parts
                    with contextlib.suppress(Exception):
                        ray.cancel(ref)

    def _stop(self, refs: list) -> None:
        """Stop running tasks too: a KeyboardInterrupt in each (its cleanup removes what it half wrote), then,
        GRACE_S later, their worker processes killed. Until a task's process is gone it holds the directory's lock
        (jobs.lock), which keeps a new run out."""
        ray = self._ray
        with shielded():
            for ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=False)
            running = refs
            with contextlib.suppress(Exception):
                _, running = ray.wait(refs, num_returns=len(refs), timeout=GRACE_S)
            # Only tasks still running: Ray 2.61's driver aborts ("Tried to complete task that was not pending",
            # exit 1) when a force-cancel meets a task that has just finished.
            for ref in running:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)

    def progress_queue(self) -> None:
        """None: with Ray, progress is counted per completed task (a queue actor would cost a worker)."""
        return None

    def close(self) -> None:
        """Disconnect from (or stop) the Ray instance this executor initialized."""
        if self._started_here and self._ray.is_initialized():
            with shielded():
                self._ray.shutdown()
        self._started_here = False
        if self._reaper is not None:  # shut down in order: the reaper (for a kill of this process) is not needed
            self._reaper.terminate()
            self._reaper.wait()
            self._reaper = None

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
