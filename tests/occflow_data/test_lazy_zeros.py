import mmap

import numpy as np

from occflow_data.lazy_zeros import MIN_MAPPED_BYTES, lazy_zeros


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
