"""ShardBatchStream and read_batch: batches of a rank's sampling plan, decoded straight into batch tensors."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from ..lazy_zeros import lazy_zeros
from ..storage.encoding import clear_written
from ..storage.packed import is_raster_key
from ..storage.reuse import OutputPool
from ..storage.sampling import plan_epoch, shard_sizes
from ..urls import is_url
from .collate import collate_samples
from .datasets import LazyDataset
from .tensors import _zeros


class ShardBatchStream(IterableDataset):
    """Iterable of collated batches for one rank and epoch, resumable at a batch index.

    Split by rank with `plan_epoch` (shard-order shuffle identical on every rank, equal batch counts) and by
    DataLoader worker at batch granularity: worker w of k yields batches start+w, start+w+k, ... Because the
    DataLoader takes batches from its workers round-robin, the loader yields batches start, start+1, ... of the
    plan in order for any k, so resuming at `start_batch` reproduces the uninterrupted order exactly.
    Use with `DataLoader(stream, batch_size=None, num_workers=k)`. With `packed`, the raster keys come as
    `PackedBatch`es and the 3D input as a `PackedVoxelBatch`, made dense by `to_device`. `channels` /
    `zero_others` select input_2d channels as storage.open_dataset does (only those channel groups are read and
    decoded); `reuse_batches`: read_batch's `reuse` (for a consumer that never edits a batch in place).
    """

    def __init__(
        self,
        root: str | Path,
        *,
        batch_size: int,
        rank: int = 0,
        world_size: int = 1,
        seed: int = 0,
        epoch: int = 0,
        start_batch: int = 0,
        shuffle: bool = True,
        equalize: str = "drop",
        drop_last: bool = True,
        columns: Sequence[str] | None = None,
        packed: bool = False,
        channels=None,
        zero_others: bool = False,
        reuse_batches: bool = False,
    ):
        self.root = root if is_url(str(root)) else Path(root)  # a dataset prefix URL stays a str
        self.reuse_batches = reuse_batches
        self._store = LazyDataset(self.root, columns, channels, zero_others)
        self.packed = bool(packed)
        self.shard_sizes = shard_sizes(self._store.get())
        self.plan = plan_epoch(
            self.shard_sizes,
            epoch=epoch,
            rank=rank,
            world_size=world_size,
            batch_size=batch_size,
            seed=seed,
            shuffle=shuffle,
            equalize=equalize,
            drop_last=drop_last,
        )
        if not 0 <= start_batch <= self.plan.num_batches:
            raise ValueError(f"start_batch {start_batch} outside [0, {self.plan.num_batches}]")
        self.start_batch = start_batch

    def __len__(self) -> int:
        return self.plan.num_batches - self.start_batch

    def __iter__(self) -> Iterator[dict]:
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        ds = self._store.get()
        for b in range(self.start_batch + worker, self.plan.num_batches, workers):
            batch = read_batch(ds, self.plan.batch(b), packed=self.packed, reuse=self.reuse_batches)
            batch["_batch_index"] = b
            yield batch


def read_batch(dataset, indices: Sequence[int], packed: bool = False, reuse: bool = False) -> dict:
    """collate_samples of dataset samples `indices`, the raster keys (input_2d, gt_*) decoded straight into the batch.

    Each raster key gets one zero-filled [B, ...] tensor (in shared memory inside a DataLoader worker, so handing
    the batch to the main process copies nothing) and every sample decodes into its row: no stacking copy.
    With `packed` they are not made dense: each raster key comes as one `PackedBatch` and the 3D input as a
    `PackedVoxelBatch`. With `reuse` (outside DataLoader workers), dense keys are decoded into the tensors of an
    earlier batch the caller has dropped (storage.reuse), saving the zeroing of fresh pages; the caller must not
    edit a batch's tensors in place then.
    """
    from ..schema.sample import sample_keys
    from ..storage.metadata import grid_from_metadata, gt_classes_from_metadata

    meta = dataset.metadata
    wanted = None if dataset.columns is None else set(dataset.columns)
    in_worker = get_worker_info() is not None
    tensors: dict[str, torch.Tensor] = {}
    written: dict[str, list] = {}  # key -> per row, where its decode wrote (pooled batches only)
    pooled: dict[str, np.ndarray] = {}
    for key, spec in sample_keys(grid_from_metadata(meta), gt_classes_from_metadata(meta)).items():
        dense_raster = not packed and is_raster_key(key)
        if dense_raster and f"{key}.ofb" in dataset.member_names and (wanted is None or key in wanted):
            shape = spec.shape
            channels = getattr(dataset, "channels", None)
            if key == "input_2d" and channels is not None and not getattr(dataset, "zero_others", False):
                shape = (len(channels), *shape[1:])
            batch_shape, dtype = (len(indices), *shape), np.dtype(spec.dtype)
            reused = None if in_worker or not reuse else _BATCH_POOL.take(key, batch_shape, dtype, _clear_rows,
                                                                            lazy_zeros)
            if reused is None:
                tensors[key] = _zeros(batch_shape, dtype, shared=in_worker)
            else:
                tensors[key], written[key] = torch.from_numpy(reused[0]), reused[1]
                written[key].extend([] for _ in indices)
                pooled[key] = reused[0]
    rows = {k: t.numpy() for k, t in tensors.items()}
    try:
        samples = [dataset.get(i, out={k: r[j] for k, r in rows.items()}, packed=packed,
                               **({"written": {k: w[j] for k, w in written.items()}} if written else {}))
                   for j, i in enumerate(indices)]
    except BaseException:
        for key, array in pooled.items():
            _BATCH_POOL.discard(key, array)
        raise
    batch = collate_samples([{k: v for k, v in s.items() if k not in tensors} for s in samples])
    batch.update(tensors)
    return batch


def _clear_rows(batch: np.ndarray, written: list) -> None:
    """Zero what each row's decode wrote (written[j]: row j's list) and empty the list."""
    for row, w in zip(batch, written):
        clear_written(row, w)
    written.clear()


# Batches made outside DataLoader workers (the training process itself) reuse the arrays of batches the caller has
# dropped (storage.reuse); a worker's batches go to another process in fresh shared memory instead.
_BATCH_POOL = OutputPool()
