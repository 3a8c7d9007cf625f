"""The sampling plan of a dataset: which samples each rank reads in an epoch, in which order (torch-free).

The torch adapters' batch stream follows it; anything else that splits a dataset over ranks can too.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StreamPlan:
    """Which samples a rank reads in one epoch, in order (`indices` index open_dataset's samples), and how they
    batch."""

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


def shard_sizes(dataset) -> list[int]:
    """Samples per shard of an open storage dataset, in its sample order (rows of one shard are contiguous)."""
    shards = dataset.manifest.column("shard").to_pylist()
    sizes: list[int] = []
    for i, s in enumerate(shards):
        if i == 0 or s != shards[i - 1]:
            sizes.append(0)
        sizes[-1] += 1
    return sizes
