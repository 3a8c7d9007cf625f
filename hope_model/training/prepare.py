"""hope-train's set-up: everything the loop needs, checked and built before its first step (`prepare`).

In order: the data directories are checked (ground truth, one grid, the model's columns), the process group started,
RUN/last.pt read when resuming, the model built (seeded identically on every rank; pretrained encoders loaded on a
new run), the optimizer, AMP and DDP wrapped, the state restored from the checkpoint, the epoch length learnt from
the reading plan (shard sizes in the manifests, no sample read), the logs opened. What comes back is one `Run`.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from occflow_data.dataset.metadata import check_grid, check_waypoints, dataset_grid_preset, require_ground_truth

from ..checkpoint import load_checkpoint, restore_rng
from ..model.config import HopeConfig
from ..model.pretrained import warn_if_not_pretrained
from ..model.registry import create_model, model_config, without_pretrained
from .distributed import DistInfo, barrier, setup_distributed
from .interval import IntervalMeans
from ..model.inputs import model_channels, model_columns
from .loaders import epoch_length, make_eval_loader, make_train_loader, train_stream
from .optim import build_optimizer
from .run_log import JsonlLog, write_json
from .run_state import RunState, check_resumable
from .schedule import LrSchedule
from .shards import check_shard_dirs, shard_dirs
from .swa import GreedySwa
from .train_config import TrainConfig
from .validation import validate_model

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Steps:
    """How long the run is, in optimizer steps: the main (cosine) phase, then `swa.epochs` epochs of SWA."""

    per_epoch: int
    main: int
    total: int
    swa_every: int  # steps between SWA snapshots


@dataclass
class Run:
    """What `prepare` builds for the loop. `step`, `best`, `swa` and `last_eval` are the state the loop advances."""

    cfg: TrainConfig
    dist: DistInfo
    dir: Path
    model: nn.Module  # the weights (what is checkpointed)
    train_model: nn.Module  # what the loop calls: `model`, DDP-wrapped in a distributed run
    hope_cfg: HopeConfig
    optimizer: torch.optim.Optimizer
    scaler: torch.amp.GradScaler
    autocast: Callable  # a zero-argument context-manager factory: the model's forward runs under it
    channels_last: bool
    steps: Steps
    schedule: LrSchedule
    batches: Callable[[int, int], Iterable[dict]]  # (epoch, start_batch) -> this rank's batches from there on
    validate: Callable[[], dict] | None  # the challenge metrics on the validation set (None without one)
    saver: RunState  # what `run_state.save_state` writes last.pt, best.pt and swa.pt from
    metrics_log: JsonlLog
    samples_log: JsonlLog
    interval: IntervalMeans
    bar: tqdm
    step: int = 0
    best: dict | None = None
    swa: GreedySwa | None = None
    last_eval: dict | None = None
    lr: float = 0.0  # the rate of the last step

    @property
    def last_checkpoint(self) -> Path:
        return self.dir / "last.pt"


def autocast_dtype(device: torch.device, amp: bool) -> torch.dtype | None:
    """The autocast dtype of a run: bf16 on GPUs that have it, else fp16 (with a GradScaler); None without amp or
    off CUDA (CPU autocast is slow and not what a GPU run does; the op-level tests turn it on here)."""
    if not amp or device.type != "cuda":
        return None
    return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16


def prepare(cfg: TrainConfig) -> Run:
    """Check the inputs, build (or restore) everything `train` runs, and open the run directory's logs."""
    train_dirs = shard_dirs(cfg.data.shards)
    all_dirs = train_dirs + ([cfg.data.val_shards] if cfg.data.val_shards else [])
    for shards in all_dirs:
        require_ground_truth(shards, "hope-train")  # before anything is started or written
    dist = setup_distributed(cfg.device)
    run_dir = Path(cfg.out)
    if dist.is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
    barrier(dist)
    if cfg.deterministic:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True)
    if cfg.swa.epochs and not cfg.data.val_shards:
        raise ValueError("--swa-epochs needs --val-shards: greedy SWA keeps a snapshot only if validation holds")
    grid = check_shard_dirs(train_dirs)
    if cfg.model.grid is not None:
        check_grid(train_dirs[0], cfg.model.grid, "the config (model.grid)")

    ckpt = _resume_checkpoint(cfg, run_dir)
    if ckpt is not None:
        model_args = without_pretrained(ckpt["model_args"])  # the weights are the checkpoint's
        check_resumable(ckpt, cfg, dist)
    else:  # the grid and the waypoint count are the dataset's
        model_args = dict(variant=cfg.model.variant, preset=cfg.model.preset, grid=grid,
                          num_waypoints=dataset_grid_preset(train_dirs[0]).num_waypoints, **cfg.model.overrides)
    for d in all_dirs:
        check_grid(d, model_args["grid"], "the model")
    hope_cfg = model_config(**model_args)
    check_waypoints(all_dirs, hope_cfg.num_waypoints)
    columns, channels = model_columns(hope_cfg), model_channels(hope_cfg)
    check_shard_dirs(train_dirs, columns)
    if ckpt is None and dist.is_main:
        warn_if_not_pretrained(hope_cfg)

    torch.manual_seed(cfg.seed)  # identical initial weights on every rank
    np.random.seed(cfg.seed)
    model = create_model(**model_args).to(dist.device)
    loaded = model.pretrained_weights() if ckpt is None else []
    for weights in loaded:
        if dist.is_main:
            log.info("pretrained: %s", weights.summary())
    if any(w.encoder == "swin" for w in loaded):  # config.json pins the file it started from (it feeds --config)
        sha = next(w.sha256 for w in loaded if w.encoder == "swin")
        cfg = dataclasses.replace(cfg, model=dataclasses.replace(
            cfg.model, overrides={**cfg.model.overrides, "swin_pretrained_sha256": sha}))
    # channels_last is a GPU layout; on CPUs with AVX-512, oneDNN 3.12 (torch 2.14) segfaults in the backward of a
    # strided 1x1 convolution in that layout (seen on an AMD EPYC), so the CPU keeps the default layout.
    channels_last = cfg.channels_last and dist.device.type == "cuda"
    if channels_last:
        model.to_channels_last()
    elif cfg.channels_last:
        log.warning("--channels-last is ignored on %s (a GPU memory layout)", dist.device)
    optimizer = build_optimizer(model, cfg.optim)
    amp_dtype = autocast_dtype(dist.device, cfg.amp)
    if cfg.amp and amp_dtype is None:
        log.warning("--amp is ignored on %s (mixed precision is for GPUs)", dist.device)
    scaler = torch.amp.GradScaler("cuda", enabled=amp_dtype == torch.float16)
    autocast = functools.partial(torch.autocast, dist.device.type, dtype=amp_dtype or torch.float32,
                                 enabled=amp_dtype is not None)

    step, best, swa = 0, None, None
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scaler.load_state_dict(ckpt["scaler"])
        step, best = int(ckpt["step"]), ckpt["best"]
        swa = GreedySwa.from_state_dict(ckpt["swa"]) if ckpt.get("swa") else None
        restore_rng(ckpt["rng"][dist.rank])
    else:
        torch.manual_seed(cfg.seed + 1 + dist.rank)  # per-rank stream for the latent samples
    train_model: nn.Module = model
    if dist.enabled:
        ids = [dist.device.index] if dist.device.type == "cuda" else None
        train_model = nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=True)

    per_epoch = epoch_length(cfg.data, cfg.seed, dist)
    main = cfg.main_steps(per_epoch)
    steps = Steps(per_epoch, main, main + cfg.swa.epochs * per_epoch,
                  max(1, per_epoch // max(1, cfg.swa.snapshots_per_epoch)))
    schedule = LrSchedule(cfg.optim.lr, main, cfg.optim.warmup_steps, cfg.optim.min_lr, cfg.swa.lr)
    eval_loader = make_eval_loader(cfg.data, cfg.seed, dist, columns, channels)
    metrics_log = JsonlLog(run_dir / "metrics.jsonl", dist.is_main)
    if dist.is_main:
        write_json(run_dir / "config.json", cfg.to_dict())  # feeds back as --config
    for weights in loaded:
        metrics_log.write({"step": step, "event": "pretrained", **weights.to_dict()})

    def batches(epoch: int, start_batch: int) -> Iterable[dict]:
        stream = train_stream(cfg.data, cfg.seed, dist, columns, channels, epoch, start_batch)
        return make_train_loader(stream, cfg.data, cfg.seed, dist, epoch)

    return Run(
        cfg=cfg, dist=dist, dir=run_dir, model=model, train_model=train_model, hope_cfg=hope_cfg,
        optimizer=optimizer, scaler=scaler, autocast=autocast, channels_last=channels_last, steps=steps,
        schedule=schedule, batches=batches,
        validate=None if eval_loader is None else functools.partial(
            validate_model, model, eval_loader, dist, autocast, hope_cfg),
        saver=RunState(model, optimizer, scaler, model_args, cfg, dist, per_epoch),
        metrics_log=metrics_log,
        samples_log=JsonlLog(run_dir / f"samples-rank{dist.rank}.jsonl", cfg.data.record_samples),
        interval=IntervalMeans(dist.device, cfg.data.batch_size * dist.world_size),
        bar=tqdm(total=steps.total, initial=step, disable=not (cfg.progress and dist.is_main), desc="hope-train"),
        step=step, best=best, swa=swa,
    )


def _resume_checkpoint(cfg: TrainConfig, run_dir: Path) -> dict | None:
    """RUN/last.pt when `cfg.resume` asks for it and it exists (None: a new run)."""
    path = run_dir / "last.pt"
    ckpt = load_checkpoint(path) if cfg.resume and path.is_file() else None
    if cfg.resume:
        log.info("resuming from %s at step %d" if ckpt else "no %s yet: starting a new run",
                 *((path, ckpt["step"]) if ckpt else (path,)))
    return ckpt
