"""ShardBatchStream and read_batch: a rank's batches of a reading plan, decoded straight into batch tensors.

Reading in stages, as webdataset pipes them: plan (`plan.select_samples` over one or several dataset directories, a
fraction of them; `plan.plan_epoch` over epochs and ranks) -> split over DataLoader workers (`worker_batches`) ->
read (dataset.Dataset.read: a sample's member bytes) -> decode (dataset.Dataset.decode, into the batch's own rows:
`read_batch`) -> batch (`collate_samples`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from ..memory import OutputPool, lazy_zeros
from ..format.arrays import clear_written
from ..format.packed_arrays import is_raster_key
from ..urls import is_url
from .collate import collate_samples
from .datasets import LazyDataset
from .plan import plan_epoch, select_samples
from .tensors import _zeros


class ShardBatchStream(IterableDataset):
    """Iterable of collated batches for one rank and epoch over one or several dataset directories, resumable at a
    batch index.

    `roots`: one dataset directory, or several read as one dataset in the order given (same grid and schema);
    `fraction` / `subset_seed`: keep that fixed share of their scenarios (`plan.select_samples`).
    Split by rank with `plan_epoch` (shard-order shuffle identical on every rank, equal batch counts) and by
    DataLoader worker at batch granularity: worker w of k yields batches start+w, start+w+k, ... Because the
    DataLoader takes batches from its workers round-robin, the loader yields batches start, start+1, ... of the
    plan in order for any k, so resuming at `start_batch` reproduces the uninterrupted order exactly.
    Use with `DataLoader(stream, batch_size=None, num_workers=k)`. With `packed`, the raster keys come as
    `PackedBatch`es and the 3D input as a `PackedVoxelBatch`, made dense by `to_device`. `channels` /
    `zero_others` select input_2d channels as dataset.open_dataset does (only those channel groups are read and
    decoded); `reuse_batches`: read_batch's `reuse` (for a consumer that never edits a batch in place).
    """

    def __init__(
        self,
        roots: str | Path | Sequence[str | Path],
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
        fraction: float = 1.0,
        subset_seed: int = 0,
    ):
        self.roots = [r if is_url(str(r)) else Path(r)  # a dataset prefix URL stays a str
                      for r in ([roots] if isinstance(roots, (str, os.PathLike)) else roots)]
        self.reuse_batches = reuse_batches
        self.packed = bool(packed)
        self._stores = [LazyDataset(r, columns, channels, zero_others) for r in self.roots]
        self.samples = select_samples([str(r) for r in self.roots], [s.get().manifest for s in self._stores],
                                      fraction, subset_seed)
        self.shard_sizes = list(self.samples.shard_sizes)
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

    @property
    def num_samples(self) -> int:
        """Samples the stream draws its epochs from (after `fraction`)."""
        return self.samples.num_samples

    def __len__(self) -> int:
        return self.plan.num_batches - self.start_batch

    def read(self, b: int) -> dict:
        """Batch b of the plan, read and decoded (straight into the batch's rows when it comes from one dataset)."""
        flat = np.asarray(self.plan.batch(b), dtype=np.int64)
        which, local = self.samples.which[flat], self.samples.local[flat]
        if (which == which[0]).all():
            return read_batch(self._stores[int(which[0])].get(), local.tolist(), packed=self.packed,
                              reuse=self.reuse_batches)
        stores = [self._stores[int(d)].get() for d in which]
        return collate_samples([ds.decode(ds.read(int(i)), packed=self.packed) for ds, i in zip(stores, local)])

    def __iter__(self) -> Iterator[dict]:
        for b in worker_batches(self.start_batch, self.plan.num_batches):
            batch = self.read(b)
            batch["_batch_index"] = b
            yield batch


def worker_batches(start: int, stop: int) -> range:
    """The batch indices of [start, stop) this DataLoader worker reads (all of them outside a worker)."""
    info = get_worker_info()
    worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
    return range(start + worker, stop, workers)


def read_batch(dataset, indices: Sequence[int], packed: bool = False, reuse: bool = False) -> dict:
    """collate_samples of dataset samples `indices`, the raster keys (input_2d, gt_*) decoded straight into the batch:
    the batch's buffers (`batch_buffers`), then each sample read (`dataset.read`) and decoded into its rows
    (`dataset.decode`), then the rest collated.

    Each raster key gets one zero-filled [B, ...] tensor (in shared memory inside a DataLoader worker, so handing
    the batch to the main process copies nothing) and every sample decodes into its row: no stacking copy.
    With `packed` they are not made dense: each raster key comes as one `PackedBatch` and the 3D input as a
    `PackedVoxelBatch`. With `reuse` (outside DataLoader workers), dense keys are decoded into the tensors of an
    earlier batch the caller has dropped (memory.OutputPool), saving the zeroing of fresh pages; the caller must not
    edit a batch's tensors in place then.
    """
    tensors, written, pooled = batch_buffers(dataset, len(indices), packed, reuse)
    rows = {k: t.numpy() for k, t in tensors.items()}
    try:
        samples = [dataset.decode(raw, out={k: r[j] for k, r in rows.items()}, packed=packed,
                                  **({"written": {k: w[j] for k, w in written.items()}} if written else {}))
                   for j, raw in enumerate(map(dataset.read, indices))]
    except BaseException:
        for key, array in pooled.items():
            _BATCH_POOL.discard(key, array)
        raise
    batch = collate_samples([{k: v for k, v in s.items() if k not in tensors} for s in samples])
    batch.update(tensors)
    return batch


def batch_buffers(dataset, size: int, packed: bool = False,
                  reuse: bool = False) -> tuple[dict[str, torch.Tensor], dict[str, list], dict[str, np.ndarray]]:
    """The all-zero [size, ...] tensor of each dense raster key the dataset decodes (none with `packed`), for its
    samples to decode into row by row; with `reuse`, from the pool where it has one (see read_batch). Returns
    (key -> tensor, key -> per-row lists of where each row's decode writes (pooled tensors only), key -> the pooled
    arrays, to hand back on a failure)."""
    from ..schema.sample import sample_keys
    from ..schema.info import grid_from_metadata, gt_classes_from_metadata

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
            batch_shape, dtype = (size, *shape), np.dtype(spec.dtype)
            reused = None if in_worker or not reuse else _BATCH_POOL.take(key, batch_shape, dtype, _clear_rows,
                                                                            lazy_zeros)
            if reused is None:
                tensors[key] = _zeros(batch_shape, dtype, shared=in_worker)
            else:
                tensors[key], written[key] = torch.from_numpy(reused[0]), reused[1]
                written[key].extend([] for _ in range(size))
                pooled[key] = reused[0]
    return tensors, written, pooled


def _clear_rows(batch: np.ndarray, written: list) -> None:
    """Zero what each row's decode wrote (written[j]: row j's list) and empty the list."""
    for row, w in zip(batch, written):
        clear_written(row, w)
    written.clear()


# Batches made outside DataLoader workers (the training process itself) reuse the arrays of batches the caller has
# dropped (memory.OutputPool); a worker's batches go to another process in fresh shared memory instead.
_BATCH_POOL = OutputPool()
