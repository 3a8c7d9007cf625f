"""Atomic, durable file writes: the one policy every writer of occflow_data follows.

A file (or a directory, such as a zarr shard) is written under a hidden temporary name beside its final path,
`.<name>.tmp-<pid>-<random>`, flushed and fsynced, renamed over the final name with os.replace, and the parent
directory is fsynced so the rename itself survives a crash. A failure removes the temporary and leaves the final
path as it was: readers see the old file or the new one, never a part.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

TMP_MARK = ".tmp-"


def temp_path(final: str | os.PathLike) -> Path:
    """A fresh hidden temporary name beside `final` (unique per process and call)."""
    final = Path(final)
    return final.with_name(f".{final.name}{TMP_MARK}{os.getpid()}-{uuid.uuid4().hex[:8]}")


def fsync_dir(directory: str | os.PathLike) -> None:
    """fsync a directory, so renames and new entries in it are on disk (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some filesystems refuse fsync on a directory; the rename is still atomic
        pass
    finally:
        os.close(fd)


def fsync_file(path: str | os.PathLike) -> None:
    """fsync a finished file by name (for files written by a library that owns its handle)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def with_path(e: OSError, path: Path) -> OSError:
    """`e` with `path` as its file name if it has none (a failed write names no file)."""
    return e if e.filename is not None or e.errno is None else OSError(e.errno, f"{e.strerror} (writing)", str(path))


def remove_path(path: str | os.PathLike, ignore_errors: bool = False) -> None:
    """Remove a file, a link or a whole directory tree at `path` (nothing there: nothing to do); with
    `ignore_errors`, what cannot be removed stays (a cleanup after a failure must not replace its error)."""
    path = Path(path)
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
    except OSError:
        if not ignore_errors:
            raise


def replace_durably(tmp: str | os.PathLike, final: str | os.PathLike) -> None:
    """Rename a finished (already fsynced) `tmp` over `final`, then fsync their directory."""
    os.replace(tmp, final)
    fsync_dir(Path(final).parent)


@contextmanager
def atomic_path(final: str | os.PathLike, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside `final` to write a file to; on success it is fsynced (unless the writer did it:
    `fsync=False`) and renamed to `final`, on any failure removed. OSErrors name `final`."""
    final = Path(final)
    tmp = temp_path(final)
    try:
        yield tmp
        if fsync and tmp.is_file():
            fsync_file(tmp)
        replace_durably(tmp, final)
    except BaseException as e:  # a full or read-only disk, or an interrupt: leave nothing half-written behind
        remove_path(tmp, ignore_errors=True)
        if isinstance(e, OSError):
            raise with_path(e, final) from e
        raise


@contextmanager
def atomic_open(final: str | os.PathLike) -> Iterator[BinaryIO]:
    """A binary file object whose contents replace `final` atomically when the block ends without error."""
    with atomic_path(final, fsync=False) as tmp:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Replace `path` with `data`, atomically and durably; returns the path."""
    with atomic_open(path) as f:
        f.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Replace `path` with `text` (UTF-8), atomically and durably; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))
