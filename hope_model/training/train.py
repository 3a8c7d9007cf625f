"""hope-train: the training loop of HOPE, in one readable function (nanoGPT style).

setup (config, distributed, data, model, optimizer) -> optional resume from RUN/last.pt -> loop over steps:
learning rate as a pure function of the step, forward under autocast, the loss in float32 outside it, backward,
clip, step, log; periodic validation under no_grad with the challenge metrics; atomic checkpoints; then the
optional SWA phase (`swa.epochs` more epochs at a constant lower rate, greedy weight averaging on validation).

Run directory: RUN/config.json (resolved config), RUN/metrics.jsonl (one JSON object per logging interval — the means of
the loss parts over it, samples/s, steps/s, peak memory (`hope_model.training.interval`) — and per eval and SWA event),
RUN/last.pt (+ best.pt on a new best validation score, swa.pt after SWA). Distributed runs use torchrun's environment
(`hope_model.training.distributed`); only rank 0 writes files. The configuration is `hope_model.training.train_config`,
the data `hope_model.training.loaders`, the optimizer `hope_model.training.optim`, validation
`hope_model.training.validation`, the resumable checkpoint `hope_model.training.run_state`, the logs
`hope_model.training.run_log`.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from occflow_data._version import __version__
from occflow_data.storage.metadata import check_grid, check_waypoints, dataset_grid_preset
from occflow_data.torch_adapters import to_device

from ..checkpoint import load_checkpoint, restore_rng, save_checkpoint
from .distributed import (
    all_gather,
    barrier,
    mean_across_ranks,
    setup_distributed,
    sync_buffers,
    weights_sha256,
)
from .interval import IntervalMeans
from .loaders import make_eval_loader, make_train_loader, model_channels, model_columns, train_stream
from .optim import build_optimizer
from .run_log import JsonlLog, write_json
from .run_state import RunState, check_resumable, save_state
from .schedule import LrSchedule, lr_at
from .shards import check_shard_dirs, shard_dirs
from .swa import GreedySwa, swapped_weights
from .train_config import TrainConfig
from .validation import validate_model

log = logging.getLogger(__name__)


@dataclass
class TrainResult:
    """What a finished (or halted) run left behind."""

    step: int
    last_checkpoint: Path
    best: dict | None
    last_eval: dict | None
    weights_sha256: list[str]


# ----------------------------------------------------------------------------------------------------------------
# The loop


def autocast_dtype(device: torch.device, amp: bool) -> torch.dtype | None:
    """The autocast dtype of a run: bf16 on GPUs that have it, else fp16 (with a GradScaler); None without amp or
    off CUDA (CPU autocast is slow and not what a GPU run does; the op-level tests turn it on here)."""
    if not amp or device.type != "cuda":
        return None
    return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16


def train(cfg: TrainConfig, halt_after: int | None = None) -> TrainResult:
    """Train (or continue training) a HOPE model as `cfg` says.

    Args:
        cfg: the resolved configuration.
        halt_after: stop after this many optimizer steps of this invocation as if the process were killed (no
            final checkpoint or eval): what a later `resume` has to recover from. For tests and time-boxed jobs.

    Returns:
        The final step, checkpoint path, best and last validation results and the weights' hash per rank.

    Raises:
        SchemaMismatchError: shards of another schema version, or train/val/checkpoint grids that differ.
        NoGroundTruthError: training or validation shards without ground truth (test split).
        ShardError: a dataset directory without a readable metadata.json.
        ValueError: bad options.
    """
    from .losses import hope_loss
    from ..model.pretrained import warn_if_not_pretrained
    from ..model.registry import create_model, model_config, without_pretrained

    # ---- setup
    from occflow_data.storage.metadata import require_ground_truth

    for shards in shard_dirs(cfg.data.shards) + ([cfg.data.val_shards] if cfg.data.val_shards else []):
        require_ground_truth(shards, "hope-train")  # before anything is started or written
    dist = setup_distributed(cfg.device)
    run = Path(cfg.out)
    if dist.is_main:
        run.mkdir(parents=True, exist_ok=True)
    barrier(dist)
    if cfg.deterministic:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True)
    if cfg.swa.epochs and not cfg.data.val_shards:
        raise ValueError("--swa-epochs needs --val-shards: greedy SWA keeps a snapshot only if validation holds")
    train_dirs = shard_dirs(cfg.data.shards)
    grid = check_shard_dirs(train_dirs)
    if cfg.model.grid is not None:
        check_grid(train_dirs[0], cfg.model.grid, "the config (model.grid)")

    ckpt_path = run / "last.pt"
    ckpt = load_checkpoint(ckpt_path) if cfg.resume and ckpt_path.is_file() else None
    if cfg.resume:
        log.info("resuming from %s at step %d" if ckpt else "no %s yet: starting a new run",
                 *((ckpt_path, ckpt["step"]) if ckpt else (ckpt_path,)))
    if ckpt is not None:
        model_args = without_pretrained(ckpt["model_args"])  # the weights are the checkpoint's
        check_resumable(ckpt, cfg, dist)
    else:  # the grid and the waypoint count are the dataset's
        model_args = dict(variant=cfg.model.variant, preset=cfg.model.preset, grid=grid,
                          num_waypoints=dataset_grid_preset(train_dirs[0]).num_waypoints, **cfg.model.overrides)
    for d in train_dirs + ([cfg.data.val_shards] if cfg.data.val_shards else []):
        check_grid(d, model_args["grid"], "the model")
    hope_cfg = model_config(**model_args)
    check_waypoints(train_dirs + ([cfg.data.val_shards] if cfg.data.val_shards else []), hope_cfg.num_waypoints)
    columns = model_columns(hope_cfg)
    check_shard_dirs(train_dirs, columns)
    if ckpt is None and dist.is_main:
        warn_if_not_pretrained(hope_cfg)
    channels = model_channels(hope_cfg)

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

    steps_per_epoch = train_stream(cfg.data, cfg.seed, dist, columns, channels, 0, 0).plan.num_batches
    main_steps = cfg.main_steps(steps_per_epoch)
    total_steps = main_steps + cfg.swa.epochs * steps_per_epoch
    swa_every = max(1, steps_per_epoch // max(1, cfg.swa.snapshots_per_epoch))
    schedule = LrSchedule(cfg.optim.lr, main_steps, cfg.optim.warmup_steps, cfg.optim.min_lr, cfg.swa.lr)
    eval_loader = make_eval_loader(cfg.data, cfg.seed, dist, columns, channels)
    metrics_log = JsonlLog(run / "metrics.jsonl", dist.is_main)
    if dist.is_main:
        write_json(run / "config.json", cfg.to_dict())  # feeds back as --config
    for weights in loaded:
        metrics_log.write({"step": step, "event": "pretrained", **weights.to_dict()})
    samples_log = JsonlLog(run / f"samples-rank{dist.rank}.jsonl", cfg.data.record_samples)

    run_state = RunState(model, optimizer, scaler, model_args, cfg, dist, steps_per_epoch)
    validate = functools.partial(validate_model, model, eval_loader, dist, autocast, hope_cfg)

    # ---- loop
    from tqdm import tqdm

    bar = tqdm(total=total_steps, initial=step, disable=not (cfg.progress and dist.is_main), desc="hope-train")
    last_eval = None
    done_here = 0
    interval = IntervalMeans(dist.device, cfg.data.batch_size * dist.world_size)
    model.train()
    while step < total_steps:
        epoch, start_batch = divmod(step, steps_per_epoch)
        stream = train_stream(cfg.data, cfg.seed, dist, columns, channels, epoch, start_batch)
        for batch in make_train_loader(stream, cfg.data, cfg.seed, dist, epoch):
            lr = lr_at(step, schedule)
            for group in optimizer.param_groups:
                group["lr"] = lr
            samples_log.write(
                {"step": step, "epoch": epoch, "batch": batch["_batch_index"], "scenario_id": batch["scenario_id"]}
            )
            batch = to_device(batch, dist.device)
            if channels_last:
                batch["input_2d"] = batch["input_2d"].contiguous(memory_format=torch.channels_last)
            with autocast():
                outputs = train_model(batch)
            loss, parts = hope_loss(outputs, batch, hope_cfg)  # float32, outside autocast
            scaler.scale(loss).backward()
            if cfg.optim.grad_clip > 0:
                scaler.unscale_(optimizer)
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
            scaler.step(optimizer)
            scaler.update()
            optimizer.zero_grad(set_to_none=True)
            step += 1
            done_here += 1
            interval.add(parts)
            bar.update(1)

            if step % cfg.log_every == 0 or step == total_steps:
                record = {
                    "step": step,
                    "epoch": epoch,
                    **interval.flush(lambda m: mean_across_ranks(m, dist)),
                    "lr": lr,
                }
                metrics_log.write(record)
                bar.set_postfix(loss=f"{record['loss']:.4g}", lr=f"{lr:.2e}")

            end_of_main = step == main_steps
            if eval_loader is not None and (end_of_main or (cfg.eval_every and step % cfg.eval_every == 0)):
                last_eval = validate()
                metrics_log.write({"step": step, "event": "eval", **last_eval})
                score = last_eval.get(cfg.best_metric)
                if step <= main_steps and score is not None and (best is None or score > best["score"]):
                    best = {"metric": cfg.best_metric, "score": score, "step": step}
                    save_state(run / "best.pt", run_state, step, best, swa)
                if end_of_main and cfg.swa.epochs and swa is None:
                    swa = GreedySwa(model.state_dict(), score)
                    metrics_log.write({"step": step, "event": "swa_start", "score": score})

            in_swa = step > main_steps and swa is not None
            if in_swa and ((step - main_steps) % swa_every == 0 or step == total_steps):
                candidate = swa.candidate(model.state_dict())
                with swapped_weights(model, candidate):
                    result = validate()
                accepted = swa.offer(candidate, result[cfg.best_metric])
                metrics_log.write(
                    {"step": step, "event": "swa_snapshot", "score": result[cfg.best_metric],
                     "accepted": accepted, "count": swa.count, "best": swa.best}
                )

            if step % cfg.ckpt_every == 0 or step == total_steps or end_of_main:
                save_state(ckpt_path, run_state, step, best, swa)
            if halt_after is not None and done_here >= halt_after:
                bar.close()
                sync_buffers(model, dist)
                return TrainResult(step, ckpt_path, best, last_eval, all_gather(weights_sha256(model), dist))
            if step >= total_steps:
                break
    bar.close()

    # ---- finish
    if swa is not None and dist.is_main:
        swa_model_state = {k: v for k, v in swa.average.items()}
        save_checkpoint(
            run / "swa.pt",
            {"model": swa_model_state, "model_args": model_args, "config": cfg.to_dict(), "step": step,
             "code_version": __version__,
             "swa": {"count": swa.count, "best": swa.best}, "best": best},
        )
    barrier(dist)
    sync_buffers(model, dist)
    hashes = all_gather(weights_sha256(model), dist)
    metrics_log.write({"step": step, "event": "done", "weights_sha256": hashes, "best": best})
    return TrainResult(step, ckpt_path, best, last_eval, hashes)
