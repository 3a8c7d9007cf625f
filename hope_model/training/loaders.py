"""The training and validation loaders of hope-train.

They read the sample keys and input_2d channels a HopeConfig reads (model.inputs) and nothing else. `train_stream`
is one rank's epoch of training batches over the `data.shards` directories (a `ShardBatchStream`: plan -> read ->
decode -> batch, resumable at a batch index), `epoch_length` the batches of an epoch, learnt from the same plan
without reading a sample; `make_train_loader` wraps a stream in a DataLoader, and `make_eval_loader` gives each rank
its share of the validation set, unpadded.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch.utils.data import DataLoader, Subset

from occflow_data.dataset import open_dataset
from occflow_data.torch_adapters import ShardBatchStream, ShardDataset, collate_samples, plan_epoch, select_samples

from ..runtime import worker_init
from .shards import shard_dirs

if TYPE_CHECKING:
    from .distributed import DistInfo
    from .train_config import DataConfig


def make_eval_loader(data: DataConfig, seed: int, dist: DistInfo, columns: list[str],
                     channels: list[int] | None = None) -> DataLoader | None:
    """This rank's share of `data.val_shards` (every world_size-th sample, no padding); None without val_shards."""
    if not data.val_shards:
        return None
    ds = ShardDataset(data.val_shards, columns=columns, packed=True, channels=channels, zero_others=True)
    n = len(ds) if data.max_eval_samples is None else min(len(ds), data.max_eval_samples)
    mine = list(range(dist.rank, n, dist.world_size))  # no padding: metric sums are all-reduced, no duplicates
    return DataLoader(
        Subset(ds, mine),
        batch_size=data.batch_size,
        shuffle=False,
        num_workers=data.num_workers,
        collate_fn=collate_samples,
        pin_memory=dist.device.type == "cuda",
        worker_init_fn=worker_init(data.num_workers),
        generator=torch.Generator().manual_seed(seed),  # never draws from the global RNG
    )


def epoch_length(data: DataConfig, seed: int, dist: DistInfo) -> int:
    """Batches per rank of one training epoch: the reading plan's, from the manifests alone."""
    dirs = shard_dirs(data.shards)
    samples = select_samples(dirs, [open_dataset(d).manifest for d in dirs], data.fraction, data.subset_seed)
    return plan_epoch(samples.shard_sizes, epoch=0, rank=dist.rank, world_size=dist.world_size,
                      batch_size=data.batch_size, seed=seed).num_batches


def train_stream(data: DataConfig, seed: int, dist: DistInfo, columns: list[str], channels: list[int] | None,
                 epoch: int, start_batch: int) -> ShardBatchStream:
    """This rank's batches of `epoch` from batch `start_batch` on (the epoch's length: `.plan.num_batches`)."""
    return ShardBatchStream(
        shard_dirs(data.shards),
        batch_size=data.batch_size,
        rank=dist.rank,
        world_size=dist.world_size,
        seed=seed,
        epoch=epoch,
        start_batch=start_batch,
        columns=columns,
        packed=True,  # non-zero entries cross from workers; to_device makes them dense on the device
        fraction=data.fraction,
        subset_seed=data.subset_seed,
        channels=channels,  # only the channel groups the model reads are decoded; all 98 kept, the others +0.0
        zero_others=True,
    )


def make_train_loader(stream: ShardBatchStream, data: DataConfig, seed: int, dist: DistInfo,
                      epoch: int) -> DataLoader:
    """A DataLoader over `stream` (batches come collated; workers split them round-robin, in order)."""
    workers = data.num_workers
    return DataLoader(
        stream,
        batch_size=None,
        num_workers=workers,
        pin_memory=dist.device.type == "cuda",
        prefetch_factor=2 if workers else None,
        worker_init_fn=worker_init(workers),
        generator=torch.Generator().manual_seed(seed + epoch),  # never draws from the global RNG
    )
