"""Torch views of rasterized datasets: a map-style dataset, a rank- and worker-split batch stream, and the collate.

The only occflow_data module that imports torch. Both views read through `occflow_data.storage` (zarr or
webdataset shards, random access through the manifest's member offsets) and open the dataset lazily inside each
process, so they can be handed to DataLoader workers (they pickle as a path plus options).

Batch layout (`collate_samples`): dense keys are stacked along a new batch axis; `input_3d_coords` of the B samples
are concatenated into int32 [N, 4] = (batch, t, row, col) with `input_3d_feats` float32 [N, 6] in the same order;
`scenario_id` becomes a list of str. Raster keys read `packed` (the `packed=` option of the views) come as
`PackedBatch`: only their non-zero entries, a few per cent of the dense bytes (a paper-preset input_2d is 231 MB of
float32); with "input_3d" packed, key "input_3d" is a `PackedVoxelBatch` (5 bytes per voxel instead of 40) in place
of input_3d_coords/input_3d_feats. DataLoader workers hand these over cheaply and `to_device` makes them the
SPEC arrays on the device that uses them.
"""

from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, IterableDataset, get_worker_info

from .lazy_zeros import lazy_zeros
from .storage.packed import PACKED_3D_KEY, PackedRaster, PackedVoxels

SPARSE_COORDS = "input_3d_coords"
SPARSE_FEATS = "input_3d_feats"


@dataclass(frozen=True)
class PackedBatch:
    """B rasters of one key as their non-zero entries: `index` [N] flat C-order positions within each sample
    (int32, or int64 for samples of 2**31 entries or more), `values` [N] bit-exact, `counts` int64 [B] entries per
    sample in batch order; everything else is +0.0. `shape` is (B, *sample shape)."""

    shape: tuple[int, ...]
    index: torch.Tensor
    values: torch.Tensor
    counts: torch.Tensor

    def to(self, device: torch.device | str, non_blocking: bool = False) -> "PackedBatch":
        """The same entries on `device`."""
        move = lambda t: t.to(device, non_blocking=non_blocking)  # noqa: E731
        return PackedBatch(self.shape, move(self.index), move(self.values), move(self.counts))

    def pin_memory(self) -> "PackedBatch":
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

    def to(self, device: torch.device | str, non_blocking: bool = False) -> "PackedVoxelBatch":
        """The same voxels on `device`."""
        return PackedVoxelBatch(*(t.to(device, non_blocking=non_blocking) for t in self._tensors()))

    def pin_memory(self) -> "PackedVoxelBatch":
        """Voxels in pinned memory (DataLoader's pin_memory=True calls this)."""
        return PackedVoxelBatch(*(t.pin_memory() for t in self._tensors()))

    def _tensors(self) -> tuple[torch.Tensor, ...]:
        return self.index, self.codes, self.table, self.counts, self.plane, self.width

    def dense(self) -> dict[str, torch.Tensor]:
        """{input_3d_coords: int32 [N, 4] (batch, t, row, col), input_3d_feats: float32 [N, 6]} on the voxels' device."""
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


def _concat(arrays: list[np.ndarray]) -> torch.Tensor:
    """np.concatenate along axis 0 into a new tensor, born in shared memory inside a DataLoader worker (so handing
    it to the main process copies nothing)."""
    shape = (sum(len(a) for a in arrays), *arrays[0].shape[1:])
    out = _zeros(shape, arrays[0].dtype, shared=get_worker_info() is not None)
    np.concatenate(arrays, axis=0, out=out.numpy())
    return out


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


class _LazyStore:
    """A storage dataset opened on first use in each process (a forked or spawned worker reopens it)."""

    def __init__(self, root: Path, columns: Sequence[str] | None, channels=None, zero_others: bool = False):
        self.root = Path(root)
        self.columns = None if columns is None else list(columns)
        self.channels = channels
        self.zero_others = zero_others
        self._ds = None
        self._pid = None

    def get(self):
        if self._ds is None or self._pid != os.getpid():
            from .storage import open_dataset

            self._ds = open_dataset(self.root, columns=self.columns, channels=self.channels,
                                    zero_others=self.zero_others)
            self._pid = os.getpid()
        return self._ds

    def __getstate__(self) -> dict:
        return {"root": self.root, "columns": self.columns, "channels": self.channels,
                "zero_others": self.zero_others, "_ds": None, "_pid": None}


class ShardDataset(Dataset):
    """Map-style dataset over a rasterized dataset directory (either format); item i = sample i of open_dataset.

    Works with `DistributedSampler` (its length is the manifest's row count, known without reading a sample) and
    with `collate_samples` as the DataLoader's collate_fn. Raster keys in `packed` come as `PackedRaster`s.
    `channels` / `zero_others`: the input_2d channels to read, as storage.open_dataset takes them (only their
    channel groups are read and decoded).
    """

    def __init__(self, root: str | Path, columns: Sequence[str] | None = None, packed: Sequence[str] = (),
                 channels=None, zero_others: bool = False):
        self.root = Path(root)
        self._store = _LazyStore(self.root, columns, channels, zero_others)
        self._len = len(self._store.get())
        self.packed = tuple(packed)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: int) -> dict:
        if not -self._len <= index < self._len:
            raise IndexError(f"{self.root}: index {index} out of range for {self._len} samples")
        return self._store.get().get(index % self._len, packed=self.packed)


@dataclass(frozen=True)
class StreamPlan:
    """Which samples a rank reads in one epoch, in order (`indices` index open_dataset's samples), and how they batch."""

    epoch: int
    rank: int
    world_size: int
    indices: tuple[int, ...]
    batch_size: int
    drop_last: bool

    @property
    def num_batches(self) -> int:
        n = len(self.indices)
        return n // self.batch_size if self.drop_last else math.ceil(n / self.batch_size)

    def batch(self, b: int) -> tuple[int, ...]:
        """Sample indices of batch b."""
        return self.indices[b * self.batch_size : (b + 1) * self.batch_size]


def plan_epoch(
    shard_sizes: Sequence[int],
    *,
    epoch: int,
    rank: int,
    world_size: int,
    batch_size: int,
    seed: int,
    shuffle: bool = True,
    equalize: str = "drop",
    drop_last: bool = True,
) -> StreamPlan:
    """Deterministic per-rank sample order of one epoch.

    The shard order is shuffled with (seed, epoch), identically on every rank; the samples of the shards in that
    order are cut into `world_size` contiguous equal blocks (so each rank reads whole shards except at the block
    edges, and no sample goes to two ranks); each block is then shuffled with (seed, epoch, rank).
    `equalize="drop"` drops the last total % world_size samples; `"pad"` wraps around to the start so every
    sample is read at least once (eval). Every rank gets the same number of batches, so DDP never waits on a
    rank that ran out.

    Args:
        shard_sizes: samples per shard, in the dataset's sample order (shard 0's samples first, ...).
        equalize: "drop" or "pad".

    Returns:
        The plan of `rank`.
    """
    if equalize not in ("drop", "pad"):
        raise ValueError(f"equalize must be 'drop' or 'pad', got {equalize!r}")
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} outside world of size {world_size}")
    starts = np.concatenate([[0], np.cumsum(shard_sizes)]).astype(np.int64)
    order = list(range(len(shard_sizes)))
    if shuffle:
        random.Random(f"{seed}/shards/{epoch}").shuffle(order)
    flat = np.concatenate([np.arange(starts[s], starts[s + 1]) for s in order] or [np.zeros(0, np.int64)])
    total = len(flat)
    per_rank = total // world_size if equalize == "drop" else math.ceil(total / world_size)
    if per_rank == 0:
        raise ValueError(f"{total} samples cannot be split over {world_size} ranks")
    take = np.arange(rank * per_rank, (rank + 1) * per_rank) % total
    block = flat[take].tolist()
    if shuffle:
        random.Random(f"{seed}/samples/{epoch}/{rank}").shuffle(block)
    plan = StreamPlan(epoch, rank, world_size, tuple(block), batch_size, drop_last)
    if plan.num_batches == 0:
        raise ValueError(f"{per_rank} samples per rank make no batch of {batch_size} (drop_last={drop_last})")
    return plan


class ShardBatchStream(IterableDataset):
    """Iterable of collated batches for one rank and epoch, resumable at a batch index.

    Split by rank with `plan_epoch` (shard-order shuffle identical on every rank, equal batch counts) and by
    DataLoader worker at batch granularity: worker w of k yields batches start+w, start+w+k, ... Because the
    DataLoader takes batches from its workers round-robin, the loader yields batches start, start+1, ... of the
    plan in order for any k, so resuming at `start_batch` reproduces the uninterrupted order exactly.
    Use with `DataLoader(stream, batch_size=None, num_workers=k)`. Raster keys in `packed` (e.g. "input_2d") come
    as `PackedBatch`es, made dense by `to_device`. `channels` / `zero_others` select input_2d channels as
    storage.open_dataset does (only those channel groups are read and decoded).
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
        packed: Sequence[str] = (),
        channels=None,
        zero_others: bool = False,
    ):
        self.root = Path(root)
        self._store = _LazyStore(self.root, columns, channels, zero_others)
        self.packed = tuple(packed)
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
            batch = read_batch(ds, self.plan.batch(b), packed=self.packed)
            batch["_batch_index"] = b
            yield batch


def read_batch(dataset, indices: Sequence[int], packed: Sequence[str] = ()) -> dict:
    """collate_samples of dataset samples `indices`, the raster keys (input_2d, gt_*) decoded straight into the batch.

    Each raster key gets one zero-filled [B, ...] tensor (in shared memory inside a DataLoader worker, so handing
    the batch to the main process copies nothing) and every sample decodes into its row: no stacking copy.
    Raster keys in `packed` are not made dense: they come as one `PackedBatch` each.
    """
    from .schema.sample import sample_keys
    from .storage.metadata import grid_from_metadata, gt_classes_from_metadata

    meta = dataset.metadata
    wanted = None if dataset.columns is None else set(dataset.columns)
    in_worker = get_worker_info() is not None
    tensors: dict[str, torch.Tensor] = {}
    for key, spec in sample_keys(grid_from_metadata(meta), gt_classes_from_metadata(meta)).items():
        raster = key == "input_2d" or key.startswith("gt_")
        if raster and key not in packed and f"{key}.ofb" in dataset.member_names and (wanted is None or key in wanted):
            shape = spec.shape
            channels = getattr(dataset, "channels", None)
            if key == "input_2d" and channels is not None and not getattr(dataset, "zero_others", False):
                shape = (len(channels), *shape[1:])
            tensors[key] = _zeros((len(indices), *shape), np.dtype(spec.dtype), shared=in_worker)
    rows = {k: t.numpy() for k, t in tensors.items()}
    samples = [dataset.get(i, out={k: r[j] for k, r in rows.items()}, packed=packed) for j, i in enumerate(indices)]
    batch = collate_samples([{k: v for k, v in s.items() if k not in tensors} for s in samples])
    batch.update(tensors)
    return batch


def _zeros(shape: tuple[int, ...], dtype: np.dtype, shared: bool) -> torch.Tensor:
    """A zero tensor whose pages are only touched where written: fresh shared memory, or numpy's lazily zeroed pages."""
    if not shared:
        return torch.from_numpy(lazy_zeros(shape, dtype))
    numel = math.prod(shape)
    storage = torch.UntypedStorage._new_shared(numel * dtype.itemsize)  # fresh, hence zero, shared memory
    return torch.empty(0, dtype=torch.from_numpy(np.zeros(0, dtype)).dtype).set_(storage, 0, shape)


def shard_sizes(dataset) -> list[int]:
    """Samples per shard of an open storage dataset, in its sample order (rows of one shard are contiguous)."""
    shards = dataset.manifest.column("shard").to_pylist()
    sizes: list[int] = []
    for i, s in enumerate(shards):
        if i == 0 or s != shards[i - 1]:
            sizes.append(0)
        sizes[-1] += 1
    return sizes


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
