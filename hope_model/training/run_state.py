"""What a resumable training checkpoint holds, how every rank writes it, and whether a run may resume from it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from occflow_data._version import __version__

from ..checkpoint import capture_rng, save_checkpoint
from .distributed import DistInfo, all_gather, barrier, sync_buffers
from .swa import GreedySwa
from .train_config import TrainConfig


@dataclass(frozen=True)
class RunState:
    """What a training checkpoint is written from, besides the step, the best score and the SWA state."""

    model: nn.Module
    optimizer: torch.optim.Optimizer
    scaler: torch.amp.GradScaler
    model_args: dict
    cfg: TrainConfig
    dist: DistInfo
    steps_per_epoch: int


def save_state(path: Path, run: RunState, step: int, best: dict | None, swa: GreedySwa | None, *,
               averaged: bool = False) -> None:
    """Write a checkpoint of the run (every rank calls it, rank 0 writes): every file of a run is written here.

    Resumable (last.pt, best.pt): weights, optimizer, scaler, data position, every rank's RNG state (each rank
    syncs buffers and hands over its RNG state first), the best score and the SWA state. With `averaged` (swa.pt):
    the greedy SWA average's weights with what built them, for hope-predict; nothing to resume from.
    """
    if averaged:
        if run.dist.is_main:
            save_checkpoint(path, {
                "model": dict(swa.average),
                "model_args": run.model_args,
                "config": run.cfg.to_dict(),
                "step": step,
                "code_version": __version__,
                "swa": {"count": swa.count, "best": swa.best},
                "best": best,
            })
        barrier(run.dist)
        return
    sync_buffers(run.model, run.dist)
    rng = all_gather(capture_rng(), run.dist)
    if run.dist.is_main:
        epoch, batch_in_epoch = divmod(step, run.steps_per_epoch)
        save_checkpoint(path, {
            "model": run.model.state_dict(),
            "model_args": run.model_args,
            "config": run.cfg.to_dict(),
            "code_version": __version__,
            "optimizer": run.optimizer.state_dict(),
            "scaler": run.scaler.state_dict(),
            "step": step,
            "data": {
                "epoch": epoch,
                "batch_in_epoch": batch_in_epoch,
                "seed": run.cfg.seed,
                "batch_size": run.cfg.data.batch_size,
                "world_size": run.dist.world_size,
            },
            "rng": rng,
            "best": best,
            "swa": swa.state_dict() if swa is not None else None,
        })
    barrier(run.dist)


def check_resumable(ckpt: dict, cfg: TrainConfig, dist: DistInfo) -> None:
    """ValueError unless `ckpt` was written with this run's seed, batch size and world size."""
    data = ckpt["data"]
    for key, now in (("seed", cfg.seed), ("batch_size", cfg.data.batch_size), ("world_size", dist.world_size)):
        if data[key] != now:
            raise ValueError(
                f"cannot resume: the checkpoint was written with {key}={data[key]}, this run has {key}={now}; "
                "the data position would not map onto the same sample order"
            )
