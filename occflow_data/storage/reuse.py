"""Dense output arrays kept from sample to sample and reused once their reader has let go of them.

A paper-preset input_2d is 231 MB, a few per cent of it non-zero. A fresh array costs the kernel's zeroing of
every page the decode touches (with huge pages, ~86% of the array for a real scene: ~25-35 ms of system time
per sample on the development VM) for ~4 ms of stores. A pooled array is taken again only when nothing but the
pool refers to it (no sample dict, view, tensor or memoryview: CPython's reference count says so), and only the
entries the last decode wrote are set back to +0.0 (encoding.clear_written), so a reader sees exactly what a
fresh np.zeros would give it — which holds only if nobody edited the array meanwhile: Dataset hands its pooled
arrays out read-only, and both users (Dataset(reuse_outputs=True), read_batch(reuse=True)) are opt-in. Two
arrays per key and shape: `for sample in dataset` holds the previous sample while the next is decoded.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

from ..format.arrays import clear_written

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

    def take(self, key: str, shape: tuple[int, ...], dtype: np.dtype, clear=clear_written,
             zeros=np.zeros) -> tuple[np.ndarray, list] | None:
        """(an all-zero array nobody else holds, its emptied written list), or None for small outputs.

        Args:
            clear: sets back to zero what the written list records (default: one decode_raster's `written`).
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
