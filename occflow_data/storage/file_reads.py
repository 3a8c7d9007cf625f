"""Reads of shard files: a window of bytes at an offset, and failures of the file layers as one ShardError.

A damaged or truncated dataset is bad input, whatever the layer that notices: every error names the file (and, for
a window, where in it), never a bare OSError.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from ..errors import OccflowError, ShardError


def read_window(fd: int, path: Path | str, offset: int, size: int) -> bytes:
    """The `size` bytes at `offset` of the open file `fd` (the shard file `path`), without moving its position;
    a failed or short read, or a window outside the file (checked before anything is allocated: the window comes
    from a manifest or an index, which may be hostile), is a ShardError naming `path` and the window."""
    with as_shard_error(path, f"cannot read bytes [{offset}, {offset + size})"):
        end = os.fstat(fd).st_size
        if 0 <= offset < 1 << 62 and 0 <= size and offset + size > end:  # (pread would allocate `size` first)
            raise ShardError(f"short read: {max(0, end - offset)} of {size} bytes", path, offset=offset)
        data = os.pread(fd, size, offset)
    if len(data) != size:
        raise ShardError(f"short read: {len(data)} of {size} bytes", path, offset=offset)
    return data


@contextlib.contextmanager
def as_shard_error(path: Path | str, what: str) -> Iterator[None]:
    """Raw failures of the file layers (OSError, pyarrow errors, KeyError, MemoryError, ...) as one ShardError
    naming `path`: a damaged dataset is bad input, whatever the layer that noticed."""
    try:
        yield
    except OccflowError:
        raise
    except MemoryError:
        raise ShardError(f"{what}: it needs more memory than there is (damaged?)", path) from None
    except Exception as e:
        reason = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        raise ShardError(f"{what}: {' '.join(reason.split())[:300]}", path) from e
