"""The reading plan of a batch stream (torch-free): which samples of which datasets, cut how over epochs, ranks and
batches — the first stage of reading (plan -> read -> decode -> batch, `stream.ShardBatchStream`).

`select_samples` makes one or several dataset directories, optionally a fixed share of their scenarios, one flat
sample list (`SampleSet`); `plan_epoch` cuts its shards into one rank's ordered batches of an epoch (`StreamPlan`).
Both read only manifests (shard sizes, scenario ids), so an epoch's length is known before any sample is read.
This module imports no torch: anything else that splits a dataset over ranks can use it too.
"""

from __future__ import annotations

import hashlib
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
@dataclass(frozen=True)
class StreamPlan:
    """Which samples a rank reads in one epoch, in order, and how they batch (`indices` index the flat samples: one
    dataset's, or a SampleSet's)."""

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




@dataclass(frozen=True)
class SampleSet:
    """The samples a stream reads: one or several dataset directories as one dataset, optionally a fixed share.

    `which[i]` / `local[i]`: the directory (index into `roots`) and the sample index in it of flat sample i;
    `shard_sizes`: flat samples per shard, in flat order (what `plan_epoch` cuts over ranks).
    """

    roots: tuple[str, ...]
    which: np.ndarray
    local: np.ndarray
    shard_sizes: tuple[int, ...]

    @property
    def num_samples(self) -> int:
        return len(self.which)

    def scenario_indices(self) -> list[tuple[str, int]]:
        """(directory, sample index in it) of every kept sample, in flat order."""
        return [(self.roots[d], int(i)) for d, i in zip(self.which, self.local)]


def select_samples(roots: Sequence[str], manifests: Sequence, fraction: float = 1.0,
                   subset_seed: int = 0) -> SampleSet:
    """The SampleSet of datasets `roots` (their manifests in sample order, as dataset.Dataset.manifest holds them).

    Several directories (e.g. WOMD training and validation, as the HOPE report trains its final models) are read as
    one dataset, in the order given. `fraction` < 1 keeps a deterministic subset (the report's "1/10 of the training
    set"): the scenarios whose hash of (subset_seed, scenario_id) ranks lowest, so the subset does not depend on how
    the data is sharded or ordered; never fewer than one.
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"data fraction must be in (0, 1], got {fraction}")
    which, local, shard, ids = [], [], [], []
    shards_before = 0
    for d, manifest in enumerate(manifests):
        sizes = shard_sizes(manifest)
        n = sum(sizes)
        which.append(np.full(n, d, np.int64))
        local.append(np.arange(n, dtype=np.int64))
        shard.append(np.repeat(np.arange(len(sizes), dtype=np.int64) + shards_before, sizes))
        shards_before += len(sizes)
        if fraction < 1.0:
            ids += [str(s) for s in manifest.column("scenario_id").to_pylist()]
    which, local, shard = (np.concatenate(x) if x else np.zeros(0, np.int64) for x in (which, local, shard))
    if fraction < 1.0:
        keep_n = max(1, int(round(fraction * len(ids))))
        order = np.lexsort((np.arange(len(ids)), subset_rank_keys(ids, subset_seed)))
        keep = np.sort(order[:keep_n])
        which, local, shard = which[keep], local[keep], shard[keep]
    return SampleSet(tuple(str(r) for r in roots), which, local, tuple(_run_lengths(shard)))


def subset_rank_keys(scenario_ids: Sequence[str], subset_seed: int) -> np.ndarray:
    """uint64 [N]: the hash of (subset_seed, scenario_id) that orders scenarios for `fraction`."""
    keys = np.empty(len(scenario_ids), dtype=np.uint64)
    for i, sid in enumerate(scenario_ids):
        keys[i] = int.from_bytes(hashlib.blake2b(f"{subset_seed}/{sid}".encode(), digest_size=8).digest(), "little")
    return keys


def _run_lengths(values: np.ndarray) -> list[int]:
    """Lengths of the runs of equal values, in order."""
    if len(values) == 0:
        return []
    edges = np.flatnonzero(np.diff(values)) + 1
    return np.diff(np.concatenate([[0], edges, [len(values)]])).tolist()


def shard_sizes(manifest) -> list[int]:
    """Samples per shard of a dataset's manifest (or an open dataset: its `.manifest`), in sample order."""
    shards = getattr(manifest, "manifest", manifest).column("shard").to_pylist()
    sizes: list[int] = []
    for i, s in enumerate(shards):
        if i == 0 or s != shards[i - 1]:
            sizes.append(0)
        sizes[-1] += 1
    return sizes
