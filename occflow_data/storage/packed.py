"""Rasters as their non-zero entries: how a decoded input_2d can travel (to a GPU, between processes) at a few per
cent of its dense size and become dense where it is used.

A paper-preset input_2d is 231 MB of float32 of which a few per cent is non-zero; `PackedRaster` holds only the
flat C-order positions and bit-exact values of those entries. Decoding into one costs no dense memory at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..lazy_zeros import lazy_zeros
from .codecs import group_rows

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


def pack_raster(header: dict, parts: list) -> PackedRaster:
    """The non-zero entries of a `raster` blob (encoding.py's header and parts), without a dense array.

    Args:
        header: the blob header (kind "raster": dtype, shape, channel_axis, groups).
        parts: its parts, in order.
    """
    shape, dtype = tuple(header["shape"]), np.dtype(header["dtype"])
    axis = header["channel_axis"]
    size = math.prod(shape)
    if axis is None:
        channels, pixels = 1, size
    elif axis == 0:
        channels = shape[0]
        pixels = size // channels if channels else 0
    else:
        channels = shape[-1]
        pixels = size // channels if channels else 0
    index_dtype = np.int32 if size < INT32_LIMIT else np.int64
    indices, values, k = [], [], 0
    for g in header["groups"]:
        for r, pix, vals in group_rows(g, parts[k : k + g["nparts"]], g["rows"], pixels):
            if not 0 <= r < channels:
                raise ValueError(f"group row {r} outside the raster's {channels} channels")
            pix = pix.astype(index_dtype)
            indices.append(pix * channels + r if axis == -1 else pix + index_dtype(r * pixels))
            values.append(np.broadcast_to(vals, pix.shape) if np.ndim(vals) == 0 else vals)
        k += g["nparts"]
    index = np.concatenate(indices) if indices else np.zeros(0, index_dtype)
    vals = np.concatenate(values).astype(np.uint32, copy=False) if values else np.zeros(0, np.uint32)
    return PackedRaster(shape, dtype, index, vals.view(dtype))
