"""Reused work buffers and the malloc setting that keeps freed memory for reuse."""

from __future__ import annotations

import ast
import subprocess
import sys
import threading

import numpy as np
import pytest

from occflow_data.scratch import scratch

_FAULTS_AFTER_REUSE = """
import resource, numpy as np
from occflow_data.scratch import reuse_freed_memory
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
