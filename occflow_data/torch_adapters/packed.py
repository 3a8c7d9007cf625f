"""Packed batches: only the non-zero entries of raster keys and voxel tables, made dense on the device using them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..memory import lazy_zeros
from ..format.packed_arrays import PACKED_3D_KEY, PackedRaster, PackedVoxels
from .tensors import SPARSE_COORDS, SPARSE_FEATS, _concat


@dataclass(frozen=True)
class PackedBatch:
    """B rasters of one key as their non-zero entries: `index` [N] flat C-order positions within each sample
    (int32, or int64 for samples of 2**31 entries or more), `values` [N] bit-exact, `counts` int64 [B] entries per
    sample in batch order; everything else is +0.0. `shape` is (B, *sample shape)."""

    shape: tuple[int, ...]
    index: torch.Tensor
    values: torch.Tensor
    counts: torch.Tensor

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PackedBatch:
        """The same entries on `device`."""
        move = lambda t: t.to(device, non_blocking=non_blocking)  # noqa: E731
        return PackedBatch(self.shape, move(self.index), move(self.values), move(self.counts))

    def pin_memory(self) -> PackedBatch:
        """Entries in pinned memory (DataLoader's pin_memory=True calls this)."""
        return PackedBatch(self.shape, self.index.pin_memory(), self.values.pin_memory(), self.counts.pin_memory())

    def dense(self) -> torch.Tensor:
        """The dense [B, ...] tensor, on the device of the entries (on CPU in lazily zeroed memory)."""
        device = self.values.device
        per_sample = math.prod(self.shape[1:])
        if device.type == "cpu":  # numpy's scatter is several times faster than torch's index_put on the CPU
            values = self.values.numpy()
            out = lazy_zeros(self.shape, values.dtype)
            flat, start = out.reshape(len(self.counts), per_sample), 0
            for b, n in enumerate(self.counts.tolist()):
                flat[b][self.index[start : start + n].numpy()] = values[start : start + n]
                start += n
            return torch.from_numpy(out)
        return self.dense_torch()

    def dense_torch(self) -> torch.Tensor:
        """`dense` in torch ops on any device (what runs on a GPU; on the CPU `dense` takes a faster numpy path)."""
        device = self.values.device
        per_sample = math.prod(self.shape[1:])
        out = torch.zeros(self.shape, dtype=self.values.dtype, device=device)
        starts = torch.arange(self.shape[0], device=device, dtype=torch.int64) * per_sample
        flat = self.index.to(torch.int64) + torch.repeat_interleave(starts, self.counts.to(device))
        out.view(-1)[flat] = self.values
        return out


@dataclass(frozen=True)
class PackedVoxelBatch:
    """The 3D inputs of B samples as voxel codes (`PackedVoxels` of each, concatenated): voxel i of sample b is at
    t * plane[b] + row * width[b] + col = `index[i]` with features `table[codes[i]]`; `counts` int64 [B] voxels per
    sample. `dense` gives the collate's input_3d_coords [N, 4] (batch, t, row, col) and input_3d_feats [N, 6]."""

    index: torch.Tensor
    codes: torch.Tensor
    table: torch.Tensor
    counts: torch.Tensor
    plane: torch.Tensor
    width: torch.Tensor

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PackedVoxelBatch:
        """The same voxels on `device`."""
        return PackedVoxelBatch(*(t.to(device, non_blocking=non_blocking) for t in self._tensors()))

    def pin_memory(self) -> PackedVoxelBatch:
        """Voxels in pinned memory (DataLoader's pin_memory=True calls this)."""
        return PackedVoxelBatch(*(t.pin_memory() for t in self._tensors()))

    def _tensors(self) -> tuple[torch.Tensor, ...]:
        return self.index, self.codes, self.table, self.counts, self.plane, self.width

    def dense(self) -> dict[str, torch.Tensor]:
        """{input_3d_coords: int32 [N, 4] (batch, t, row, col), input_3d_feats: float32 [N, 6]}, on the voxels'
        device."""
        device = self.index.device
        if device.type == "cpu":  # numpy, sample by sample: several times faster than torch's ops on the CPU
            coords = torch.empty((len(self.index), 4), dtype=torch.int32)
            c, table, start = coords.numpy(), self.table.numpy(), 0
            for b, (n, plane, width) in enumerate(zip(*(t.tolist() for t in (self.counts, self.plane, self.width)))):
                index = self.index[start : start + n].numpy()
                c[start : start + n, 0] = b
                c[start : start + n, 1], rc = np.divmod(index, plane)
                c[start : start + n, 2], c[start : start + n, 3] = np.divmod(rc, width)
                start += n
            return {SPARSE_COORDS: coords, SPARSE_FEATS: torch.from_numpy(table[self.codes.numpy()])}
        return self.dense_torch()

    def dense_torch(self) -> dict[str, torch.Tensor]:
        """`dense` in torch ops on any device (what runs on a GPU; on the CPU `dense` takes a faster numpy path)."""
        device = self.index.device
        counts = self.counts.to(device)
        b = torch.repeat_interleave(torch.arange(len(counts), device=device), counts)
        index = self.index.to(torch.int64)
        plane, width = self.plane.to(device)[b], self.width.to(device)[b]
        t = torch.div(index, plane, rounding_mode="floor")
        rc = index - t * plane
        row = torch.div(rc, width, rounding_mode="floor")
        coords = torch.stack([b, t, row, rc - row * width], dim=1).to(torch.int32)
        return {SPARSE_COORDS: coords, SPARSE_FEATS: self.table[self.codes.to(torch.int64)]}


def _pack_voxel_batch(values: list[PackedVoxels]) -> PackedVoxelBatch:
    table = values[0].table
    for i, v in enumerate(values):
        if not np.array_equal(v.table.view(np.uint32), table.view(np.uint32)):
            raise ValueError(f"{PACKED_3D_KEY}: sample {i} has another feature table than sample 0")
    index, codes = _concat([v.index for v in values]), _concat([v.codes for v in values])
    per_sample = lambda name: torch.tensor([getattr(v, name) for v in values], dtype=torch.int64)  # noqa: E731
    return PackedVoxelBatch(index, codes, torch.from_numpy(table.copy()), per_sample("nnz"), per_sample("plane"),
                            per_sample("width"))


def _pack_batch(key: str, values: list[PackedRaster]) -> PackedBatch:
    shape, dtype = values[0].shape, values[0].dtype
    for i, v in enumerate(values):
        if v.shape != shape or v.dtype != dtype:
            raise ValueError(f"{key}: sample {i} is {v.dtype}{list(v.shape)}, sample 0 is {dtype}{list(shape)}")
    counts = torch.tensor([v.nnz for v in values], dtype=torch.int64)
    return PackedBatch((len(values), *shape), _concat([v.index for v in values]), _concat([v.values for v in values]),
                       counts)
