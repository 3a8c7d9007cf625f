"""hope-train's process group: torchrun's environment, the collectives the loop uses, and a weights hash per rank.

Distributed runs use torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK): gloo on CPU, NCCL on GPU. Every helper
here is a no-op (or the identity) in a single process.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class DistInfo:
    """This process's rank, the world size, its local rank and the device it trains on."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: str) -> DistInfo:
    """Read torchrun's environment; start the process group (NCCL on GPU, gloo on CPU) when WORLD_SIZE > 1."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    dev = torch.device(device)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"--device {device} asked for, but torch sees no CUDA device")
        dev = torch.device("cuda", local if world > 1 else (dev.index or 0))
        torch.cuda.set_device(dev)
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
    return DistInfo(rank, world, local, dev)


def end_distributed() -> None:
    """Destroy the process group, if one was started, before the process exits: a gloo group left to interpreter
    shutdown can abort the process ("terminate called without an active exception") after its work is done."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


def weights_sha256(model: nn.Module) -> str:
    """Hash of every parameter and buffer, to check that ranks (or runs) hold identical weights."""
    h = hashlib.sha256()
    for k, v in sorted(model.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def all_gather(obj, dist: DistInfo) -> list:
    """Every rank's `obj`, in rank order ([obj] in one process)."""
    if not dist.enabled:
        return [obj]
    out = [None] * dist.world_size
    torch.distributed.all_gather_object(out, obj)
    return out


def sync_buffers(model: nn.Module, dist: DistInfo) -> None:
    """Give every rank rank 0's buffers (BatchNorm running statistics drift apart between DDP's forward syncs)."""
    if dist.enabled:
        for b in model.buffers():
            torch.distributed.broadcast(b, src=0)


def barrier(dist: DistInfo) -> None:
    """Wait for every rank (nothing in one process)."""
    if dist.enabled:
        torch.distributed.barrier()


def mean_across_ranks(values: dict[str, float], dist: DistInfo) -> dict[str, float]:
    """The mean over ranks of each value (every rank has the same keys: the loss parts)."""
    if not dist.enabled:
        return values
    keys = sorted(values)
    x = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=dist.device)
    torch.distributed.all_reduce(x)
    x /= dist.world_size
    return dict(zip(keys, x.tolist()))
