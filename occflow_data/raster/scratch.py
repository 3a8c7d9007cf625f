"""Work buffers reused from call to call within a thread, so hot paths do not fault in fresh pages for temporaries."""

from __future__ import annotations

import threading

import numpy as np

_local = threading.local()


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
