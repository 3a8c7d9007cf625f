"""All-zero arrays whose memory the kernel provides page by page on first write, for big, mostly empty outputs.

numpy asks for transparent huge pages on every allocation of 4 MiB or more (madvise(MADV_HUGEPAGE)). When the
host's free memory is fragmented, a huge-page fault stalls in page compaction, and it zeroes 2 MiB for any write
into it, which makes decoding big, mostly empty batches (a paper-preset input_2d, a few per cent of it non-zero)
much slower at times. A private anonymous mapping without the hint costs only the 4 KiB pages actually written,
and reads of untouched pages map the kernel's shared zero page. Where huge pages are plentiful they are faster for
dense writes, which is why the rasterizer, whose 2D drawing writes much more of the raster, keeps np.zeros
(measurements: docs/BENCHMARKS.md, "Huge pages"). Used by the shard decoder and the torch adapters.
"""

from __future__ import annotations

import math
import mmap

import numpy as np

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
