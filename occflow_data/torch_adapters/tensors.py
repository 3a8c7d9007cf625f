"""Batch tensors born where they are used: shared memory inside a DataLoader worker, lazily zeroed pages elsewhere."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.utils.data import get_worker_info

from ..memory import lazy_zeros

SPARSE_COORDS = "input_3d_coords"
SPARSE_FEATS = "input_3d_feats"


def _zeros(shape: tuple[int, ...], dtype: np.dtype, shared: bool) -> torch.Tensor:
    """A zero tensor whose pages are only touched where written: fresh shared memory, or numpy's lazily zeroed pages."""
    if not shared:
        return torch.from_numpy(lazy_zeros(shape, dtype))
    numel = math.prod(shape)
    storage = torch.UntypedStorage._new_shared(numel * dtype.itemsize)  # fresh, hence zero, shared memory
    return torch.empty(0, dtype=torch.from_numpy(np.zeros(0, dtype)).dtype).set_(storage, 0, shape)


def _concat(arrays: list[np.ndarray]) -> torch.Tensor:
    """np.concatenate along axis 0 into a new tensor, born in shared memory inside a DataLoader worker (so handing
    it to the main process copies nothing)."""
    shape = (sum(len(a) for a in arrays), *arrays[0].shape[1:])
    out = _zeros(shape, arrays[0].dtype, shared=get_worker_info() is not None)
    np.concatenate(arrays, axis=0, out=out.numpy())
    return out
