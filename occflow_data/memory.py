"""Memory on the hot paths, in one place: what keeps the kernel from faulting in and zeroing fresh pages per sample.

- Work buffers kept from call to call within a thread (`scratch`, `thread_cached`), and freed memory kept by the
  allocator (`reuse_freed_memory`), so temporaries reuse the previous sample's pages.
- All-zero arrays whose pages come on first write (`lazy_zeros`), for big, mostly empty outputs. numpy asks for
  transparent huge pages on every allocation of 4 MiB or more (madvise(MADV_HUGEPAGE)); when the host's free
  memory is fragmented a huge-page fault stalls in page compaction and zeroes 2 MiB for any write into it. A
  private anonymous mapping without the hint costs only the 4 KiB pages written, and reads of untouched pages map
  the kernel's shared zero page. Where huge pages are plentiful they are faster for dense writes, which is why the
  rasterizer, whose 2D drawing writes much more of the raster, keeps np.zeros (docs/BENCHMARKS.md, "Huge pages").
- Dense outputs kept from sample to sample and reused once their reader has let go of them (`OutputPool`, opt-in:
  Dataset(reuse_outputs=True), torch_adapters.read_batch(reuse=True)). A pooled array is taken again only when
  nothing but the pool refers to it (no sample dict, view, tensor or memoryview: CPython's reference count says so)
  and only the entries the last decode wrote are set back to +0.0 (the caller's `clear`, e.g.
  format.arrays.clear_written), so a reader sees exactly what a fresh np.zeros would give it — which holds only if
  nobody edited the array meanwhile: Dataset hands its pooled arrays out read-only. Two arrays per key and shape:
  `for sample in dataset` holds the previous sample while the next is decoded. What it saves: docs/BENCHMARKS.md.
"""

from __future__ import annotations

import ctypes
import math
import mmap
import platform
import sys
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


# -- lazily zeroed arrays ----------------------------------------------------------------------------------------

MIN_MAPPED_BYTES = 1 << 20  # below this, np.zeros (the malloc heap) is cheaper than a mapping of its own


def lazy_zeros(shape: tuple[int, ...] | int, dtype: np.dtype | type = np.float32) -> np.ndarray:
    """A writable, C-contiguous all-zero array; from its own private anonymous mapping when it is 1 MiB or more.

    The mapping is released when the array and every view of it are gone.
    """
    shape = (shape,) if isinstance(shape, int) else tuple(int(n) for n in shape)
    dtype = np.dtype(dtype)
    count = math.prod(shape)
    nbytes = count * dtype.itemsize
    if nbytes < MIN_MAPPED_BYTES or not hasattr(mmap, "MAP_PRIVATE"):
        return np.zeros(shape, dtype)
    buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    return np.frombuffer(buf, dtype, count=count).reshape(shape)


# -- reused outputs ---------------------------------------------------------------------------------------------

MIN_POOLED_BYTES = 1 << 20  # smaller outputs come from malloc's heap without fresh pages
DEPTH = 2


class OutputPool:
    """Up to DEPTH reusable all-zero outputs per (key, shape, dtype), each with where its last decode wrote.

    Threads may share a pool (an array is handed to one caller at a time); a pickled pool arrives empty."""

    def __init__(self) -> None:
        self._entries: dict[tuple, list[list]] = {}  # [array, written list]
        self._lock = threading.Lock()

    def __reduce__(self):
        return OutputPool, ()

    def take(self, key: str, shape: tuple[int, ...], dtype: np.dtype, clear: Callable[[np.ndarray, list], None],
             zeros=np.zeros) -> tuple[np.ndarray, list] | None:
        """(an all-zero array nobody else holds, its emptied written list), or None for small outputs.

        Args:
            clear: sets back to zero what the written list records (format.arrays.clear_written for the `written`
                of one decode_raster).
            zeros: makes a new all-zero array when none is free.
        """
        dtype = np.dtype(dtype)
        if int(np.prod(shape)) * dtype.itemsize < MIN_POOLED_BYTES:
            return None
        with self._lock:
            entries = self._entries.setdefault((key, tuple(shape), dtype.str), [])
            for j, entry in enumerate(entries):
                # 2 = the list slot + getrefcount's own argument: no sample, view or tensor holds the array
                if sys.getrefcount(entry[0]) == 2:
                    entries.append(entries.pop(j))  # most recently used last
                    array, written = entry[0], entry[1]  # (now held here: no other caller can take it)
                    break
            else:
                array, written = None, []
        if array is not None:
            array.flags.writeable = True  # (Dataset hands its arrays out read-only)
            clear(array, written)
            return array, written
        array = zeros(shape, dtype)
        with self._lock:
            entries.append([array, written])
            if len(entries) > DEPTH:
                entries.pop(0)  # its array stays with whoever holds it
        return array, written

    def discard(self, key: str, array: np.ndarray) -> None:
        """Forget `array` (a decode into it failed part way: what it holds is unknown)."""
        with self._lock:
            for entries in self._entries.values():
                entries[:] = [e for e in entries if e[0] is not array]

    def clear(self) -> None:
        """Release every pooled array."""
        with self._lock:
            self._entries = {}
