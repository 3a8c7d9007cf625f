"""collate_samples: a list of samples -> one batch (dense keys stacked, voxels concatenated with a batch column)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import get_worker_info

from ..format.packed_arrays import PACKED_3D_KEY, PackedRaster, PackedVoxels
from .packed import _pack_batch, _pack_voxel_batch
from .tensors import SPARSE_COORDS, SPARSE_FEATS, _concat, _zeros


def collate_samples(samples: Sequence[dict]) -> dict:
    """Stack samples into one batch; sparse 3D coords get the batch index as their first column.

    Args:
        samples: dicts of numpy arrays (SPEC §5 keys, any subset, the same keys in every sample).

    Returns:
        dict of tensors: dense keys [B, ...]; `input_3d_coords` int32 [N, 4] (batch, t, row, col) and
        `input_3d_feats` float32 [N, 6] concatenated in batch order; `scenario_id` a list of B str; a key whose
        values are `PackedRaster`s a `PackedBatch`.
    """
    if not samples:
        raise ValueError("collate_samples needs at least one sample")
    samples = _unify_3d(samples)
    keys = list(samples[0])
    for i, s in enumerate(samples[1:], 1):
        if list(s) != keys and set(s) != set(keys):
            raise ValueError(f"sample {i} has keys {sorted(s)}, sample 0 has {sorted(keys)}")
    batch: dict = {}
    in_worker = get_worker_info() is not None  # then tensors are born in shared memory: the hand-off copies nothing
    for key in keys:
        values = [s[key] for s in samples]
        if key == SPARSE_COORDS:
            coords = [np.asarray(c, dtype=np.int32).reshape(-1, 3) for c in values]
            out = _zeros((sum(map(len, coords)), 4), np.dtype(np.int32), shared=in_worker)
            rows, start = out.numpy(), 0
            for b, c in enumerate(coords):
                rows[start : start + len(c), 0] = b
                rows[start : start + len(c), 1:] = c
                start += len(c)
            batch[key] = out
        elif key == SPARSE_FEATS:
            batch[key] = _concat([np.asarray(v, np.float32) for v in values])
        elif isinstance(values[0], str):
            batch[key] = list(values)
        elif isinstance(values[0], PackedRaster):
            batch[key] = _pack_batch(key, values)
        elif isinstance(values[0], PackedVoxels):
            batch[key] = _pack_voxel_batch(values)
        else:
            batch[key] = _stack(key, [np.asarray(v) for v in values])
    return batch


def _unify_3d(samples: Sequence[dict]) -> Sequence[dict]:
    """Samples whose 3D input came packed made plain when others of the batch have plain arrays (a voxel table)."""
    if not any(PACKED_3D_KEY in s for s in samples) or all(PACKED_3D_KEY in s for s in samples):
        return samples
    out = []
    for s in samples:
        if PACKED_3D_KEY in s:
            s = dict(s)
            s[SPARSE_COORDS], s[SPARSE_FEATS] = s.pop(PACKED_3D_KEY).dense()
        out.append(s)
    return out


def _stack(key: str, arrays: list[np.ndarray]) -> torch.Tensor:
    """Stack with one copy at most: straight into shared memory inside a DataLoader worker (what it would copy the
    batch into anyway), none for a single sample in the main process."""
    shape = arrays[0].shape
    for i, a in enumerate(arrays):
        if a.shape != shape:
            raise ValueError(f"{key}: sample {i} has shape {a.shape}, sample 0 has {shape}")
    in_worker = get_worker_info() is not None
    if len(arrays) == 1 and not in_worker:
        a = arrays[0] if arrays[0].flags.writeable else arrays[0].copy()
        return torch.from_numpy(a).unsqueeze(0)
    first = torch.from_numpy(arrays[0] if arrays[0].flags.writeable else arrays[0].copy())
    out = torch.empty((len(arrays),) + tuple(shape), dtype=first.dtype)
    if in_worker:
        out.share_memory_()
    out[0].copy_(first)
    for b, a in enumerate(arrays[1:], 1):
        out[b].copy_(torch.from_numpy(a if a.flags.writeable else a.copy()))
    return out
