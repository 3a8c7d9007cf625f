"""The rasterize lock of a dataset directory: one run at a time, and no task process writing once its run is over.

DIR/.rasterize.lock is held with flock(2), by the run and by each of its task processes:
- A run takes it exclusively to start (refused while another run or any task process holds it), checks and cleans
  the directory, then holds it shared while its tasks run.
- Every task holds it shared for as long as it writes, in its own process (a local worker, a Ray worker, or the
  driver itself). It only opens the file, never creates it: a task whose run has ended (the file removed, or held
  exclusively by a new run) is refused before it writes anything. So a worker that outlived its run — which
  `occflow_data.parallel.lifetime` prevents anyway — can never write beside another run, and a new run cannot start
  while such a worker lives.
- When the run ends, however it ends, it takes the lock exclusively again, which succeeds only when no task process
  holds it any more, and removes the file; otherwise the file stays (harmless: the next run takes it).
flock is the filesystem's: on a local disk exact, on network filesystems as good as their lock support.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from ..dataset.names import LOCK_NAME
from .config import JobConfigError


def _same_file(fd: int, path: Path) -> bool:
    """Whether `path` still names the file open as `fd` (a run that ended may have removed or replaced it)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


class DirectoryLock:
    """The run's hold on DIR/.rasterize.lock: `acquire` (exclusive), `share` (while tasks run), `release`."""

    def __init__(self, out_dir: str | os.PathLike):
        self.path = Path(out_dir) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock exclusively; JobConfigError if another run (or a task process of one) holds it."""
        for _ in range(10):  # the file may be removed by the run that held it between our open and our flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise JobConfigError(f"another rasterize run is writing {self.path.parent} (it holds "
                                     f"{self.path})") from None
            if _same_file(fd, self.path):
                self._fd = fd
                return
            os.close(fd)
        raise JobConfigError(f"{self.path}: the lock file keeps being replaced; is another rasterize run starting?")

    def share(self) -> None:
        """Hold the lock shared, so this run's task processes can hold it too (a new run still cannot)."""
        try:
            fcntl.flock(self._fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:  # the conversion is not atomic: another run took it in between
            raise JobConfigError(f"another rasterize run took {self.path.parent} as this one started") from None

    def release(self) -> None:
        """Remove the lock file if no task process holds it any more, and let go of it."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # a task process still holds it (or another run took it meanwhile): leave it
            pass
        else:
            if _same_file(fd, self.path):
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
        finally:
            os.close(fd)

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextlib.contextmanager
def task_lock(out_dir: str | os.PathLike) -> Iterator[None]:
    """Hold DIR/.rasterize.lock shared while a task writes; JobConfigError if its run is over (see the module)."""
    path = Path(out_dir) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
    except FileNotFoundError:
        raise JobConfigError(f"{path} is gone: the rasterize run this task belongs to has ended; "
                             "nothing was written") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise JobConfigError(f"{path} is held by another rasterize run: the run this task belongs to has "
                                 "ended; nothing was written") from None
        if not _same_file(fd, path):
            raise JobConfigError(f"{path} was replaced: the rasterize run this task belongs to has ended; "
                                 "nothing was written")
        yield
    finally:
        os.close(fd)
