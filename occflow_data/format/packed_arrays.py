"""Rasters as their non-zero entries and the sparse 3D input as voxel codes: how decoded samples can travel (to a
GPU, between processes) at a fraction of their SPEC §5 size and take that form where they are used.

A paper-preset input_2d is 231 MB of float32 of which a few per cent is non-zero; `PackedRaster` holds only the
flat C-order positions and bit-exact values of those entries. The 3D input of a real scene is 0.4-0.8 M voxels,
36 bytes each as SPEC arrays (int32 coords, float32 feats); `PackedVoxels` keeps 5: a flat position and a code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..memory import lazy_zeros
from ..schema.voxels import CODE_FEATURES

INT32_LIMIT = 1 << 31


@dataclass(frozen=True)
class PackedRaster:
    """A raster of `shape` and `dtype` that is +0.0 except at the flat C-order positions `index` (int32, or int64
    for rasters of 2**31 entries or more; each at most once), which hold `values` (of `dtype`, bit for bit)."""

    shape: tuple[int, ...]
    dtype: np.dtype
    index: np.ndarray
    values: np.ndarray

    @property
    def nnz(self) -> int:
        """Stored entries."""
        return len(self.index)

    @property
    def nbytes(self) -> int:
        """Bytes of the entries (what a hand-off copies)."""
        return self.index.nbytes + self.values.nbytes

    def dense(self, out: np.ndarray | None = None) -> np.ndarray:
        """The dense raster (into `out`, all zero, of `shape` and `dtype`, when given)."""
        if out is None:
            out = lazy_zeros(self.shape, self.dtype)
        elif out.shape != self.shape or out.dtype != self.dtype or not out.flags.c_contiguous:
            raise ValueError(f"output buffer {out.dtype}{list(out.shape)} does not fit {self.dtype}{list(self.shape)}")
        out.reshape(-1)[self.index] = self.values
        return out


def is_raster_key(key: str) -> bool:
    """Whether sample key `key` is one of the big rasters (input_2d, gt_*): what reads pack (`packed=True`) or
    decode into given and reused buffers (dense)."""
    return key == "input_2d" or key.startswith("gt_")


PACKED_3D_KEY = "input_3d"  # the key of a PackedVoxels, standing for input_3d_coords and input_3d_feats


@dataclass(frozen=True)
class PackedVoxels:
    """The sparse 3D input as voxel i at flat position `index[i]` = t * plane + row * width + col (int32, ascending,
    so in SPEC order) with features `table[codes[i]]` (codes uint8, table float32 [K, 6])."""

    plane: int
    width: int
    index: np.ndarray
    codes: np.ndarray
    table: np.ndarray

    @property
    def nnz(self) -> int:
        """Voxels."""
        return len(self.index)

    @property
    def nbytes(self) -> int:
        """Bytes of the per-voxel arrays (what a hand-off copies)."""
        return self.index.nbytes + self.codes.nbytes

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """The SPEC §5 arrays: input_3d_coords int32 [N, 3] (t, row, col) and input_3d_feats float32 [N, 6]."""
        t, rc = np.divmod(self.index, self.plane)
        row, col = np.divmod(rc, self.width)
        return np.stack([t, row, col], axis=1).astype(np.int32), self.table[self.codes]


def pack_voxel_codes(codes: np.ndarray, pixels: np.ndarray, height: int, width: int) -> PackedVoxels:
    """PackedVoxels of the non-zero codes (uint8 [T, U] at flat pixels [U], increasing) of a T x height x width grid."""
    plane = height * width
    if codes.shape[0] * plane >= INT32_LIMIT:
        raise ValueError(f"a {codes.shape[0]} x {height} x {width} voxel grid is too big for int32 positions")
    present = codes != 0
    n = int(np.count_nonzero(present))
    index, values = np.empty(n, np.int32), np.empty(n, np.uint8)
    pix32 = pixels.astype(np.int32)
    start = 0
    for t in range(codes.shape[0]):  # sorted by (t, pixel), i.e. SPEC order
        u = np.flatnonzero(present[t])
        stop = start + len(u)
        np.add(pix32[u], np.int32(t * plane), out=index[start:stop])
        np.take(codes[t], u, out=values[start:stop])
        start = stop
    return PackedVoxels(plane, width, index, values, CODE_FEATURES)
