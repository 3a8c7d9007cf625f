"""Memory reuse on the hot paths: work buffers kept from call to call within a thread, and freed memory kept by
the allocator, so temporaries do not fault in (and the kernel does not zero) fresh pages on every sample."""

from __future__ import annotations

import ctypes
import platform
import threading
from collections.abc import Callable, Hashable
from typing import TypeVar

import numpy as np

T = TypeVar("T")

_local = threading.local()
# glibc mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def scratch(name: str, shape: tuple[int, ...], dtype: np.dtype | type) -> np.ndarray:
    """This thread's uninitialised buffer `name` of `shape` and `dtype`.

    The next request for `name` in the same thread returns the same memory, so a caller must finish with the buffer
    before asking again and must never return it or keep a view of it.
    """
    buffers = _local.__dict__.setdefault("buffers", {})
    buf = buffers.get(name)
    dtype = np.dtype(dtype)
    if buf is None or buf.shape != tuple(shape) or buf.dtype != dtype:
        buf = buffers[name] = np.empty(shape, dtype)
    return buf


def thread_cached(key: Hashable, make: Callable[[], T]) -> T:
    """This thread's object `key`, made by `make()` on the thread's first request (scratch planes of a grid size).

    The same rule as `scratch`: one user at a time per thread; nothing keeps a reference past its call.
    """
    objects = _local.__dict__.setdefault("objects", {})
    obj = objects.get(key)
    if obj is None:
        obj = objects[key] = make()
    return obj


def reuse_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 1 << 30) -> bool:
    """Make this process's malloc keep freed memory for reuse instead of handing it back to the kernel (glibc only).

    By default glibc serves large blocks with fresh mmaps and trims the heap after frees, so every sample's
    temporaries and outputs of a few MB come as new pages that fault in 4 KiB at a time, zeroed by the kernel
    (its cost per paper-preset sample: docs/BENCHMARKS.md). With blocks below `mmap_threshold` taken from the heap and
    up to `trim_threshold` bytes of free heap kept, they reuse the previous sample's memory. The process keeps its
    peak heap resident; blocks above the threshold (the 231 MB input_2d) are unaffected. Meant for worker
    processes that rasterize or decode many samples.

    Returns:
        True where applied (glibc), False elsewhere.
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    mallopt = ctypes.CDLL(None).mallopt
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(mallopt(_M_TRIM_THRESHOLD, trim_threshold))
