"""to_device: a batch onto the device that uses it, packed keys made dense there."""

from __future__ import annotations

import torch

from .packed import PackedBatch, PackedVoxelBatch


def to_device(batch: dict, device: torch.device | str, non_blocking: bool = True) -> dict:
    """Move the tensors of a batch to `device`, packed ones made dense there (other values as they are).

    A `PackedBatch` becomes the dense tensor of its key; a `PackedVoxelBatch` (key "input_3d") becomes the keys
    input_3d_coords and input_3d_feats.
    """
    out = {}
    for k, v in batch.items():
        if isinstance(v, PackedBatch):
            v = v.to(device, non_blocking=non_blocking).dense()
        elif isinstance(v, PackedVoxelBatch):
            out.update(v.to(device, non_blocking=non_blocking).dense())
            continue
        elif torch.is_tensor(v):
            v = v.to(device, non_blocking=non_blocking)
        out[k] = v
    return out
