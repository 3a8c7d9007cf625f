"""hope-train's training data: one or several rasterized dataset directories, optionally a fixed fraction of them.

Several directories (e.g. WOMD training and validation, as the report trains its final models) are read as one
dataset, in the order given: they must share the schema version and grid preset and hold every column the model
reads (`check_shard_dirs`). `fraction` < 1 keeps a deterministic subset (Table 2's "1/10 of the training set"): the
scenarios whose hash of (subset_seed, scenario_id) ranks lowest, so the subset does not depend on how the data is
sharded or ordered. The batch stream splits by rank and DataLoader worker exactly like
`occflow_data.torch_adapters.ShardBatchStream` (same `plan_epoch`, same resumable batch order); with one directory
and fraction 1 it yields the same batches.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from collections.abc import Iterator, Sequence

import numpy as np
from torch.utils.data import IterableDataset, get_worker_info

from occflow_data.errors import SchemaMismatchError
from occflow_data.storage.metadata import dataset_grid
from occflow_data.torch_adapters import LazyDataset, collate_samples, plan_epoch, read_batch, shard_sizes


def shard_dirs(value: str | Sequence[str]) -> list[str]:
    """The dataset directories of a `data.shards` value (one path, or a list of paths)."""
    dirs = [value] if isinstance(value, (str, os.PathLike)) else list(value)
    return [str(d) for d in dirs if str(d)]


def check_shard_dirs(dirs: Sequence[str], columns: Sequence[str] | None = None) -> str:
    """The common grid preset of `dirs`; SchemaMismatchError naming the directory that differs or lacks a column."""
    from occflow_data.storage import open_dataset

    if not dirs:
        raise ValueError("no training dataset directory given (--shards)")
    grids = [dataset_grid(d) for d in dirs]
    for d, g in zip(dirs[1:], grids[1:]):
        if g != grids[0]:
            raise SchemaMismatchError(
                f"dataset is at grid preset {g!r} but {dirs[0]} is at {grids[0]!r}; every --shards directory must "
                "be of the same preset", path=str(Path(d) / "metadata.json"))
    if columns is not None:
        from occflow_data.storage.encoding import member_keys

        for d in dirs:
            known = {k for m in open_dataset(d).member_names for k in member_keys(m)} | {"scenario_id"}
            missing = sorted(set(columns) - known)
            if missing:
                raise SchemaMismatchError(f"dataset lacks {missing}, which the model reads", path=str(d))
    return grids[0]


def subset_rank_keys(scenario_ids: Sequence[str], subset_seed: int) -> np.ndarray:
    """uint64 [N]: the hash of (subset_seed, scenario_id) that orders scenarios for `fraction`."""
    keys = np.empty(len(scenario_ids), dtype=np.uint64)
    for i, sid in enumerate(scenario_ids):
        keys[i] = int.from_bytes(hashlib.blake2b(f"{subset_seed}/{sid}".encode(), digest_size=8).digest(), "little")
    return keys


def _shard_runs(shard_of: np.ndarray) -> list[int]:
    """Lengths of the runs of equal values (the samples per shard, in sample order)."""
    if len(shard_of) == 0:
        return []
    edges = np.flatnonzero(np.diff(shard_of)) + 1
    return np.diff(np.concatenate([[0], edges, [len(shard_of)]])).tolist()


class MultiShardBatchStream(IterableDataset):
    """Collated batches of one rank and epoch over several dataset directories, resumable at a batch index.

    Args:
        roots: dataset directories, read as one dataset in this order.
        fraction: keep this share of the scenarios (deterministic, see the module docstring); 1 keeps all.
        subset_seed: seed of that choice (not of the shuffle, which is `seed`).
        channels, zero_others: the input_2d channels to read, as storage.open_dataset takes them.
        The other arguments are ShardBatchStream's.
    """

    def __init__(
        self,
        roots: Sequence[str],
        *,
        batch_size: int,
        rank: int = 0,
        world_size: int = 1,
        seed: int = 0,
        epoch: int = 0,
        start_batch: int = 0,
        columns: Sequence[str] | None = None,
        packed: bool = False,
        fraction: float = 1.0,
        subset_seed: int = 0,
        channels: Sequence[int] | None = None,
        zero_others: bool = False,
    ):
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"data fraction must be in (0, 1], got {fraction}")
        self.roots = [str(r) for r in roots]
        self._stores = [LazyDataset(r, columns, channels, zero_others) for r in self.roots]
        self.packed = bool(packed)
        which, local, shard, ids = [], [], [], []
        shards_before = 0
        for d, store in enumerate(self._stores):
            ds = store.get()
            sizes = shard_sizes(ds)  # samples of one shard are contiguous in the dataset's order
            which.append(np.full(len(ds), d, np.int64))
            local.append(np.arange(len(ds), dtype=np.int64))
            shard.append(np.repeat(np.arange(len(sizes), dtype=np.int64) + shards_before, sizes))
            shards_before += len(sizes)
            if fraction < 1.0:
                ids += [str(s) for s in ds.manifest.column("scenario_id").to_pylist()]
        which, local, shard = (np.concatenate(x) if x else np.zeros(0, np.int64) for x in (which, local, shard))
        if fraction < 1.0:
            keep_n = max(1, int(round(fraction * len(ids))))
            order = np.lexsort((np.arange(len(ids)), subset_rank_keys(ids, subset_seed)))
            keep = np.sort(order[:keep_n])
            which, local, shard = which[keep], local[keep], shard[keep]
        self._which, self._local = which, local
        self.num_samples = len(which)
        self.shard_sizes = _shard_runs(shard)
        self.plan = plan_epoch(self.shard_sizes, epoch=epoch, rank=rank, world_size=world_size,
                               batch_size=batch_size, seed=seed)
        if not 0 <= start_batch <= self.plan.num_batches:
            raise ValueError(f"start_batch {start_batch} outside [0, {self.plan.num_batches}]")
        self.start_batch = start_batch

    def __len__(self) -> int:
        return self.plan.num_batches - self.start_batch

    def scenario_indices(self) -> list[tuple[str, int]]:
        """(directory, sample index in it) of every kept sample, in the stream's flat order."""
        return [(self.roots[d], int(i)) for d, i in zip(self._which, self._local)]

    def read(self, b: int) -> dict:
        """Batch b of the plan."""
        flat = np.asarray(self.plan.batch(b), dtype=np.int64)
        which, local = self._which[flat], self._local[flat]
        if (which == which[0]).all():
            return read_batch(self._stores[int(which[0])].get(), local.tolist(), packed=self.packed)
        samples = [self._stores[int(d)].get().get(int(i), packed=self.packed) for d, i in zip(which, local)]
        return collate_samples(samples)

    def __iter__(self) -> Iterator[dict]:
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        for b in range(self.start_batch + worker, self.plan.num_batches, workers):
            batch = self.read(b)
            batch["_batch_index"] = b
            yield batch
