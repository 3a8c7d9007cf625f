"""Child processes end with the command that started them, whatever ends it.

- In the command (`stop_signals_raise`): SIGTERM, SIGHUP and SIGINT raise `Terminated` in the main thread, so its
  cleanup runs — the pool loops stop their workers (`stop_processes`) before the command exits, and the files it
  holds (locks, shared memory, temporaries) are released or removed. SIGTERM's and SIGHUP's default would kill the
  command at once and leave its workers running.
- In every worker (`child_start`, the initializer of the pools): a thread waits for the command's process to end
  (a pidfd on Linux, else polling) and then stops the worker — SIGTERM to its own main thread, so a task in progress
  unwinds and removes its temporaries, and SIGKILL `GRACE_S` later. So a command killed with SIGKILL (nothing of it
  runs) still takes its workers along. A terminal's Ctrl-C, which reaches every process of the group, is left to the
  command: workers ignore SIGINT and are stopped by its cleanup.
- `end_with_parent`, for workers started by others (torch's DataLoader): the watching thread, and on Linux
  PR_SET_PDEATHSIG when the command is the worker's direct parent.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
GRACE_S = 5.0  # a stopped worker's time to unwind before SIGKILL
_PR_SET_PDEATHSIG = 1


class Terminated(KeyboardInterrupt):
    """A stop signal (SIGTERM, SIGHUP, SIGINT) reached this process; raised in its main thread so cleanup runs.

    A KeyboardInterrupt, so whatever handles Ctrl-C handles it; `exit_code` is the shell's 128 + signal number.
    """

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


_stopping = threading.Event()
_shielded = 0  # > 0 while children are being stopped: a further signal must not break that off
_in_task = False  # in a worker: a task is running (a stop signal unwinds it) or not (the worker exits at once)


def stopping() -> bool:
    """Whether a stop signal has reached this process (its cleanup should stop children, not wait for them)."""
    return _stopping.is_set()


_stop_signal: int | None = None


def stop_signal() -> int | None:
    """The first stop signal that reached this process, or None (a library may turn Terminated into a plain
    KeyboardInterrupt on its way up: Ray's wait does; the tools still exit with this signal's code)."""
    return _stop_signal


def _raise_terminated(signum: int, frame: Any) -> None:
    global _stop_signal
    _stopping.set()
    if _stop_signal is None:
        _stop_signal = int(signum)
    if _shielded:
        return
    raise Terminated(signum)


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Within: further stop signals are noted but raise nothing, so a cleanup that stops children runs to its end."""
    global _shielded
    _shielded += 1
    try:
        yield
    finally:
        _shielded -= 1


@contextlib.contextmanager
def stop_signals_raise() -> Iterator[None]:
    """Within: SIGTERM, SIGHUP and SIGINT raise Terminated in the main thread (see the module docstring).

    Outside the main thread (where handlers cannot be set) a no-op. The previous handlers come back on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_terminated) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def keeping_stop_signals() -> Iterator[None]:
    """Within: a library that installs its own handlers for the stop signals (Ray's driver aborts on SIGTERM) gets
    them replaced by ours again on the way out, where ours were set (stop_signals_raise)."""
    ours = {s for s in STOP_SIGNALS if signal.getsignal(s) is _raise_terminated}
    try:
        yield
    finally:
        if threading.current_thread() is threading.main_thread():
            for s in ours:
                signal.signal(s, _raise_terminated)


def stop_processes(processes: Iterable[Any], grace: float = GRACE_S) -> None:
    """Stop `processes` (multiprocessing.Process objects): SIGTERM, then SIGKILL those alive after `grace` seconds;
    returns when all have ended. Further stop signals to this process are held off meanwhile."""
    with shielded():
        procs = [p for p in processes if p.is_alive()]
        for p in procs:
            with contextlib.suppress(OSError, ValueError):
                p.terminate()
        deadline = time.monotonic() + grace
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
        for p in procs:
            if p.is_alive():
                with contextlib.suppress(OSError, ValueError):
                    p.kill()
                p.join(grace)


# -- in a worker -----------------------------------------------------------------------------------------------------


def _wait_for_exit(pid: int) -> None:
    """Return when process `pid` has ended (at once if it is gone already)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    except (AttributeError, OSError):  # not Linux >= 5.3: poll
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return
            except PermissionError:
                pass
            time.sleep(0.2)
    try:
        select.select([fd], [], [])  # a pidfd turns readable when its process ends
    finally:
        os.close(fd)


def _watch(pid: int, grace: float) -> None:
    _wait_for_exit(pid)
    with contextlib.suppress(OSError):  # the main thread, so a blocking read there is interrupted too
        signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
    time.sleep(grace)
    os.kill(os.getpid(), signal.SIGKILL)


def end_with_parent(pid: int, grace: float = GRACE_S) -> None:
    """In a child process: end this process when process `pid` ends (SIGTERM, SIGKILL `grace` s later)."""
    if sys.platform.startswith("linux") and os.getppid() == pid:
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != pid and not pid_alive(pid):  # it ended before the watch started
        os._exit(128 + signal.SIGTERM)
    threading.Thread(target=_watch, args=(pid, grace), name=f"end-with-{pid}", daemon=True).start()


def end_with_parent_worker(pid: int, worker_id: int) -> None:
    """A torch DataLoader `worker_init_fn` (functools.partial(end_with_parent_worker, os.getpid())): the worker
    ends with process `pid`."""
    end_with_parent(pid)


def pid_alive(pid: int) -> bool:
    """Whether a process of this pid exists (one of another user's counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _child_stop(signum: int, frame: Any) -> None:
    if _stopping.is_set():  # unwinding already: a second signal (the pool's own terminate) must not cut it short
        return
    if _in_task:
        _stopping.set()
        raise Terminated(signum)  # unwinds the task: its cleanup removes what it had half written
    os._exit(128 + signum)


def child_start(parent_pid: int, initializer: Callable[..., Any] | None = None, initargs: tuple = ()) -> None:
    """The initializer of every worker process of a pool: it ends with `parent_pid` and on SIGTERM / SIGHUP
    (a task in progress unwinds first, see run_in_child), ignores SIGINT; then `initializer(*initargs)`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _child_stop)
    signal.signal(signal.SIGHUP, _child_stop)
    end_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def run_in_child(fn: Callable[[Any], Any], item: Any) -> Any:
    """fn(item) in a worker started with child_start: a stop signal during it unwinds `fn` (its finally blocks and
    handlers run), then the worker exits without taking another item."""
    global _in_task
    _in_task = True
    try:
        return fn(item)
    except Terminated as e:
        os._exit(e.exit_code)
    finally:
        _in_task = False
