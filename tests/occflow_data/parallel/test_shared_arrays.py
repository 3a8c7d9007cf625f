"""Shared-memory blocks that carry arrays to worker processes."""

from __future__ import annotations

import pickle
from multiprocessing import shared_memory

import numpy as np
import pytest

from occflow_data.parallel import SharedArrayRing


def test_put_open_release_close():
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    b = np.array([[1, -2], [3, 4]], np.int8)
    size = SharedArrayRing.size_of({"a": a, "b": b})
    assert size >= a.nbytes + b.nbytes and size % 64 == 0
    ring = SharedArrayRing(2, size)
    try:
        r1 = ring.put({"a": a, "b": b})
        r2 = ring.put({"a": a * 2})
        assert r1 is not None and r2 is not None and r1.block != r2.block
        assert ring.put({"a": a}) is None  # both blocks in use
        got = pickle.loads(pickle.dumps(r1)).open()  # what a worker receives
        np.testing.assert_array_equal(got["a"], a)
        np.testing.assert_array_equal(got["b"], b)
        assert got["b"].dtype == np.int8 and not got["a"].flags.writeable
        np.testing.assert_array_equal(r2.open()["a"], a * 2)
        ring.release(r1)
        r3 = ring.put({"a": a + 1})
        assert r3 is not None and r3.block == r1.block
        np.testing.assert_array_equal(r3.open()["a"], a + 1)
        assert ring.put({"big": np.zeros(size + 1, np.uint8)}) is None  # does not fit
        names = [r1.block, r2.block]
    finally:
        ring.close()
    for name in names:
        with pytest.raises(FileNotFoundError):
            shared_memory.SharedMemory(name=name)
