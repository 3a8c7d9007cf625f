"""occflow_data.memory: reused work buffers, the malloc setting that keeps freed memory for reuse, and lazily zeroed
arrays (the pooled outputs: tests/occflow_data/dataset/test_reuse.py)."""

from __future__ import annotations

import ast
import mmap
import subprocess
import sys
import threading

import numpy as np
import pytest

from occflow_data.memory import MIN_MAPPED_BYTES, lazy_zeros, scratch

_FAULTS_AFTER_REUSE = """
import resource, numpy as np
from occflow_data.memory import reuse_freed_memory
assert reuse_freed_memory()
faults = []
for _ in range(4):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a = np.empty(8 << 20, np.uint8)
    a[::4096] = 1
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    del a
print(faults)
"""


def test_scratch_reuses_memory_per_name_shape_and_thread():
    a = scratch("test.a", (4, 5), np.uint16)
    assert a.shape == (4, 5) and a.dtype == np.uint16
    assert scratch("test.a", (4, 5), np.uint16) is a
    assert scratch("test.b", (4, 5), np.uint16) is not a
    b = scratch("test.a", (2, 3), np.float32)
    assert b.shape == (2, 3) and b.dtype == np.float32 and not np.shares_memory(a, b)
    other = []
    t = threading.Thread(target=lambda: other.append(scratch("test.a", (2, 3), np.float32)))
    t.start()
    t.join()
    assert not np.shares_memory(other[0], b)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc malloc setting")
def test_freed_memory_is_reused_without_page_faults():
    # In a child process: the setting is process-wide.
    out = subprocess.run([sys.executable, "-c", _FAULTS_AFTER_REUSE], capture_output=True, text=True, check=True)
    faults = ast.literal_eval(out.stdout.strip())
    assert faults[0] > 0  # the first 8 MB block is new memory
    assert max(faults[1:]) < 16, faults  # later blocks reuse it (4 KiB pages would take 2048 faults)


def _owner(a: np.ndarray):
    """The object that owns the memory of `a` (the end of its .base chain)."""
    while isinstance(a, np.ndarray) and a.base is not None:
        a = a.base
    return a.obj if isinstance(a, memoryview) else a


def test_big_arrays_are_zero_writable_and_own_mapping():
    a = lazy_zeros((3, 512, 512), np.float32)
    assert a.shape == (3, 512, 512) and a.dtype == np.float32 and a.flags.c_contiguous and a.flags.writeable
    assert isinstance(_owner(a), mmap.mmap) and a.nbytes >= MIN_MAPPED_BYTES
    assert not a.any()
    a[1, 2, 3] = 5.0
    view = a[1]
    del a
    assert view[2, 3] == 5.0 and view.sum() == 5.0  # the mapping lives as long as a view of it


def test_small_arrays_and_int_shapes():
    b = lazy_zeros(10, np.uint8)
    assert b.shape == (10,) and b.dtype == np.uint8 and not b.any() and not isinstance(_owner(b), mmap.mmap)
    c = lazy_zeros((2, 1 << 20), np.int16)
    assert isinstance(_owner(c), mmap.mmap) and c.dtype == np.int16 and not c.any()
