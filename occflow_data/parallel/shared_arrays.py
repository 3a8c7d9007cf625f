"""Hand arrays to worker processes through shared memory instead of pickling them down a pipe.

The parent owns a ring of equal blocks (`SharedArrayRing`): `put` copies a dict of arrays into a free block and
returns a small picklable `SharedArrays` reference; the worker's `open` maps the block and returns read-only views
(no copy); the parent `release`s the block when the worker's answer is back, and `close` unlinks every block.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

_ALIGN = 64


@dataclass(frozen=True)
class SharedArrays:
    """Where a dict of arrays lies: the block's name and (key, dtype, shape, byte offset) of each array."""

    block: str
    layout: tuple[tuple[str, str, tuple[int, ...], int], ...]

    def open(self) -> dict[str, np.ndarray]:
        """Read-only views of the arrays (the block stays mapped in this process)."""
        buf = _attached(self.block).buf
        out = {}
        for key, dtype, shape, offset in self.layout:
            a = np.ndarray(shape, np.dtype(dtype), buffer=buf, offset=offset)
            a.flags.writeable = False
            out[key] = a
        return out


_attached_blocks: dict[str, shared_memory.SharedMemory] = {}


def _attached(name: str) -> shared_memory.SharedMemory:
    block = _attached_blocks.get(name)
    if block is None:
        block = _attached_blocks[name] = shared_memory.SharedMemory(name=name)
    return block


def _layout(arrays: Mapping[str, np.ndarray]) -> tuple[tuple[tuple[str, str, tuple[int, ...], int], ...], int]:
    layout, offset = [], 0
    for key, a in arrays.items():
        layout.append((key, a.dtype.str, a.shape, offset))
        offset += -(-a.nbytes // _ALIGN) * _ALIGN
    return tuple(layout), offset


class SharedArrayRing:
    """`count` shared blocks of `nbytes` each, owned by this process."""

    def __init__(self, count: int, nbytes: int):
        self.nbytes = nbytes
        self._blocks: list[shared_memory.SharedMemory] = []
        try:
            for _ in range(count):
                self._blocks.append(shared_memory.SharedMemory(create=True, size=max(nbytes, 1)))
        except BaseException:
            self.close()
            raise
        self._free = list(range(count))
        self._used: dict[str, int] = {}

    def put(self, arrays: Mapping[str, np.ndarray]) -> SharedArrays | None:
        """Copy `arrays` into a free block; None when none is free or they do not fit."""
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        layout, size = _layout(arrays)
        if not self._free or size > self.nbytes or any(a.dtype.hasobject for a in arrays.values()):
            return None
        i = self._free.pop()
        block = self._blocks[i]
        for (key, dtype, shape, offset) in layout:
            np.copyto(np.ndarray(shape, np.dtype(dtype), buffer=block.buf, offset=offset), arrays[key])
        self._used[block.name] = i
        return SharedArrays(block.name, layout)

    def release(self, ref: SharedArrays) -> None:
        """The block of `ref` may be reused."""
        self._free.append(self._used.pop(ref.block))

    def close(self) -> None:
        """Unmap and remove every block."""
        for block in self._blocks:
            block.close()
            block.unlink()
        self._blocks = []
        self._free = []

    @staticmethod
    def size_of(arrays: Mapping[str, np.ndarray]) -> int:
        """Bytes a block needs for `arrays`."""
        return _layout({k: np.asarray(v) for k, v in arrays.items()})[1]
