"""hope-train: the training loop of HOPE, in one readable function (nanoGPT style).

setup (config, distributed, data, model, optimizer) -> optional resume from RUN/last.pt -> loop over steps:
learning rate as a pure function of the step, forward + loss under autocast, backward, clip, step, log;
periodic validation under no_grad with the challenge metrics; atomic checkpoints; then the optional SWA phase
(`swa.epochs` more epochs at a constant lower rate, greedy weight averaging on validation).

Run directory: RUN/config.json (resolved config), RUN/metrics.jsonl (one JSON object per logging interval — the
means of the loss parts over it, samples/s, steps/s, peak memory (`hope_model.interval`) — and per eval and SWA
event), RUN/last.pt (+ best.pt on a new best validation score, swa.pt after SWA). Distributed runs use torchrun's
environment (RANK, WORLD_SIZE, LOCAL_RANK): gloo on CPU, NCCL on GPU; only rank 0 writes files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Subset

from occflow_data._version import __version__
from occflow_data.schema import gt_key
from occflow_data.storage.metadata import check_grid
from occflow_data.torch_adapters import ShardDataset, collate_samples, to_device

from .checkpoint import capture_rng, load_checkpoint, restore_rng, save_checkpoint
from .interval import IntervalMeans
from .schedule import LrSchedule, lr_at
from .shards import MultiShardBatchStream, check_shard_dirs, shard_dirs
from .swa import GreedySwa, swapped_weights
from .validation import evaluate

log = logging.getLogger(__name__)

PRIMARY_METRIC = "vehicles_flow_warped_occupancy_auc"
DEFAULT_MAX_STEPS = 1000


@dataclass
class DataConfig:
    """Where the samples come from and how they batch.

    shards: one dataset directory or a list of them (read as one dataset, `hope_model.shards`).
    fraction: train on this deterministic share of the scenarios (Table 2: 0.1), chosen by `subset_seed`.
    """

    shards: str | list[str] = ""
    val_shards: str | None = None
    fraction: float = 1.0
    subset_seed: int = 0
    batch_size: int = 2
    num_workers: int = 0
    max_eval_samples: int | None = None  # validate on the first N samples only
    record_samples: bool = False  # each rank appends its batches' scenario ids to RUN/samples-rank<r>.jsonl


@dataclass
class ModelConfig:
    """What `hope_model.create_model` is called with (the grid comes from the shards)."""

    variant: str = "swin"
    preset: str = "tiny"
    grid: str | None = None  # if set, the shards must be at this grid preset (Table 2: "challenge", 80 m inputs)
    overrides: dict = field(default_factory=dict)  # HopeConfig fields


@dataclass
class OptimConfig:
    """AdamW and the cosine schedule (HOPE report: lr 2.5e-4, weight decay 0.01)."""

    lr: float = 2.5e-4
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 0
    min_lr: float = 0.0
    grad_clip: float = 1.0  # max gradient norm; 0 disables clipping (not in the report: off in its configs)
    decay_norms_and_biases: bool = False  # False: no weight decay on biases and norm scales (not in the report)


@dataclass
class SwaConfig:
    """Greedy SWA after the main phase: `epochs` more epochs at `lr`, a snapshot `snapshots_per_epoch` times each."""

    epochs: int = 0
    lr: float = 2.5e-5
    snapshots_per_epoch: int = 4


@dataclass
class TrainConfig:
    """Everything a training run depends on; written resolved to RUN/config.json and into every checkpoint."""

    out: str = ""
    max_steps: int | None = None  # optimizer steps of the main phase; None: `epochs`, or DEFAULT_MAX_STEPS
    epochs: int | None = None  # or the main phase in passes over the training data (not with max_steps)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    swa: SwaConfig = field(default_factory=SwaConfig)
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda | cuda:N
    amp: bool = False  # bf16 autocast on GPUs that have it, else fp16 with a GradScaler; ignored on CPU
    log_every: int = 10
    eval_every: int = 0  # 0: validate only at the end of the main phase
    ckpt_every: int = 100
    resume: bool = False  # continue from RUN/last.pt if it exists
    deterministic: bool = False  # torch.use_deterministic_algorithms(True)
    channels_last: bool = False  # model and input_2d in channels_last memory format (GPU convolutions)
    progress: bool = True
    best_metric: str = PRIMARY_METRIC

    def __post_init__(self) -> None:
        if self.max_steps is not None and self.epochs is not None:
            raise ValueError(f"give max_steps ({self.max_steps}) or epochs ({self.epochs}), not both")
        for name in ("max_steps", "epochs"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be at least 1, got {value}")

    def main_steps(self, steps_per_epoch: int) -> int:
        """Optimizer steps of the main (cosine) phase."""
        if self.max_steps is not None:
            return self.max_steps
        if self.epochs is not None:
            return self.epochs * steps_per_epoch
        return DEFAULT_MAX_STEPS

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_SECTIONS = {"data": DataConfig, "model": ModelConfig, "optim": OptimConfig, "swa": SwaConfig}


def config_from_dict(d: dict) -> TrainConfig:
    """Build a TrainConfig from nested dicts (a --config file or a checkpoint); unknown keys raise ValueError."""
    top = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(d) - top)
    if unknown:
        raise ValueError(f"unknown config keys {unknown}; valid keys are {sorted(top)}")
    kwargs = {}
    for k, v in d.items():
        if k in _SECTIONS:
            cls = _SECTIONS[k]
            names = {f.name for f in dataclasses.fields(cls)}
            bad = sorted(set(v) - names)
            if bad:
                raise ValueError(f"unknown config keys {bad} in section {k!r}; valid keys are {sorted(names)}")
            v = cls(**v)
            if isinstance(v, OptimConfig):
                v.betas = tuple(v.betas)
        kwargs[k] = v
    return TrainConfig(**kwargs)


@dataclass
class TrainResult:
    """What a finished (or halted) run left behind."""

    step: int
    last_checkpoint: Path
    best: dict | None
    last_eval: dict | None
    weights_sha256: list[str]


# ----------------------------------------------------------------------------------------------------------------
# Setup helpers


@dataclass(frozen=True)
class DistInfo:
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


def model_columns(hope_cfg) -> list[str]:
    """Sample keys the model and its loss read (the sparse 3D input only for models with the 3D encoder)."""
    cols = ["scenario_id", "input_2d"]
    if hope_cfg.use_3d:
        cols += ["input_3d_coords", "input_3d_feats"]
    return cols + [gt_key("vehicles", f) for f in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")]


def model_channels(hope_cfg) -> list[int] | None:
    """input_2d channels the model reads (None: all 98); without enriched inputs only occupancy and road_all,
    so the loaders read and decode only those channel groups (the others stay +0.0)."""
    if getattr(hope_cfg, "enriched_inputs", True):
        return None
    from .hope import basic_input_mask

    return [int(c) for c in torch.nonzero(basic_input_mask()).flatten().tolist()]


def build_optimizer(model: nn.Module, cfg: OptimConfig) -> torch.optim.AdamW:
    """AdamW; weight decay on weight matrices and kernels only, or with `decay_norms_and_biases` on everything."""
    if cfg.decay_norms_and_biases:
        params = [p for p in model.parameters() if p.requires_grad]
        return torch.optim.AdamW(params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)
    decay = [p for p in model.parameters() if p.requires_grad and p.dim() >= 2]
    no_decay = [p for p in model.parameters() if p.requires_grad and p.dim() < 2]
    groups = [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=cfg.lr, betas=tuple(cfg.betas))


def weights_sha256(model: nn.Module) -> str:
    """Hash of every parameter and buffer, to check that ranks (or runs) hold identical weights."""
    h = hashlib.sha256()
    for k, v in sorted(model.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _all_gather(obj, dist: DistInfo) -> list:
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


def _barrier(dist: DistInfo) -> None:
    if dist.enabled:
        torch.distributed.barrier()


class JsonlLog:
    """Append-only JSON-lines log (rank 0 only)."""

    def __init__(self, path: Path, enabled: bool):
        self.path, self.enabled = path, enabled

    def write(self, record: dict) -> None:
        if self.enabled:
            with open(self.path, "a") as f:
                f.write(json.dumps(record) + "\n")


# ----------------------------------------------------------------------------------------------------------------
# Data


def _packed_keys(columns: list[str]) -> list[str]:
    """What the loaders hand over packed: the raster keys among `columns` (input_2d, gt_*) and the 3D input."""
    keys = [c for c in columns if c == "input_2d" or c.startswith("gt_")]
    return keys + (["input_3d"] if "input_3d_coords" in columns else [])


def _eval_loader(cfg: TrainConfig, dist: DistInfo, columns: list[str], channels: list[int] | None = None) -> DataLoader | None:
    if not cfg.data.val_shards:
        return None
    ds = ShardDataset(cfg.data.val_shards, columns=columns, packed=_packed_keys(columns), channels=channels,
                      zero_others=True)
    n = len(ds) if cfg.data.max_eval_samples is None else min(len(ds), cfg.data.max_eval_samples)
    mine = list(range(dist.rank, n, dist.world_size))  # no padding: metric sums are all-reduced, no duplicates
    return DataLoader(
        Subset(ds, mine),
        batch_size=cfg.data.batch_size,
        shuffle=False,
        num_workers=cfg.data.num_workers,
        collate_fn=collate_samples,
        pin_memory=dist.device.type == "cuda",
        generator=torch.Generator().manual_seed(cfg.seed),  # never draws from the global RNG
    )


def _train_loader(cfg: TrainConfig, dist: DistInfo, columns: list[str], epoch: int, start_batch: int,
                  channels: list[int] | None = None):
    stream = MultiShardBatchStream(
        shard_dirs(cfg.data.shards),
        batch_size=cfg.data.batch_size,
        rank=dist.rank,
        world_size=dist.world_size,
        seed=cfg.seed,
        epoch=epoch,
        start_batch=start_batch,
        columns=columns,
        packed=_packed_keys(columns),  # non-zero entries cross from workers; to_device makes them dense on the device
        fraction=cfg.data.fraction,
        subset_seed=cfg.data.subset_seed,
        channels=channels,  # only the channel groups the model reads are decoded; all 98 kept, the others +0.0
        zero_others=True,
    )
    workers = cfg.data.num_workers
    loader = DataLoader(
        stream,
        batch_size=None,
        num_workers=workers,
        pin_memory=dist.device.type == "cuda",
        prefetch_factor=2 if workers else None,
        generator=torch.Generator().manual_seed(cfg.seed + epoch),  # never draws from the global RNG
    )
    return stream, loader


# ----------------------------------------------------------------------------------------------------------------
# The loop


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
    from .pretrained import warn_if_not_pretrained
    from .registry import create_model, model_config, without_pretrained

    # ---- setup
    from occflow_data.storage.metadata import require_ground_truth

    for shards in shard_dirs(cfg.data.shards) + ([cfg.data.val_shards] if cfg.data.val_shards else []):
        require_ground_truth(shards, "hope-train")  # before anything is started or written
    dist = setup_distributed(cfg.device)
    run = Path(cfg.out)
    if dist.is_main:
        run.mkdir(parents=True, exist_ok=True)
    _barrier(dist)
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
        _check_resumable(ckpt, cfg, dist)
    else:
        model_args = dict(variant=cfg.model.variant, preset=cfg.model.preset, grid=grid, **cfg.model.overrides)
    for d in train_dirs + ([cfg.data.val_shards] if cfg.data.val_shards else []):
        check_grid(d, model_args["grid"], "the model")
    hope_cfg = model_config(**model_args)
    columns = model_columns(hope_cfg)
    check_shard_dirs(train_dirs, columns)
    if ckpt is None and dist.is_main:
        warn_if_not_pretrained(hope_cfg)
    channels = model_channels(hope_cfg)

    torch.manual_seed(cfg.seed)  # identical initial weights on every rank
    np.random.seed(cfg.seed)
    model = create_model(**model_args).to(dist.device)
    if cfg.channels_last:
        model.to_channels_last()
    optimizer = build_optimizer(model, cfg.optim)
    amp_dtype = None
    if cfg.amp and dist.device.type == "cuda":
        amp_dtype = torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    elif cfg.amp:
        log.warning("--amp is ignored on %s (mixed precision is for GPUs)", dist.device)
    scaler = torch.amp.GradScaler("cuda", enabled=amp_dtype == torch.float16)

    def autocast():
        return torch.autocast(dist.device.type, dtype=amp_dtype or torch.float32, enabled=amp_dtype is not None)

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

    _, probe = _train_loader(cfg, dist, columns, 0, 0, channels)
    steps_per_epoch = probe.dataset.plan.num_batches
    main_steps = cfg.main_steps(steps_per_epoch)
    total_steps = main_steps + cfg.swa.epochs * steps_per_epoch
    swa_every = max(1, steps_per_epoch // max(1, cfg.swa.snapshots_per_epoch))
    schedule = LrSchedule(cfg.optim.lr, main_steps, cfg.optim.warmup_steps, cfg.optim.min_lr, cfg.swa.lr)
    eval_loader = _eval_loader(cfg, dist, columns, channels)
    metrics_log = JsonlLog(run / "metrics.jsonl", dist.is_main)
    if dist.is_main:
        _write_json(run / "config.json", cfg.to_dict())  # feeds back as --config
    samples_log = JsonlLog(run / f"samples-rank{dist.rank}.jsonl", cfg.data.record_samples)

    def checkpoint(path: Path) -> None:
        sync_buffers(model, dist)
        rng = _all_gather(capture_rng(), dist)
        if dist.is_main:
            epoch, batch_in_epoch = divmod(step, steps_per_epoch)
            state = {
                "model": model.state_dict(),
                "model_args": model_args,
                "config": cfg.to_dict(),
                "code_version": __version__,
                "optimizer": optimizer.state_dict(),
                "scaler": scaler.state_dict(),
                "step": step,
                "data": {
                    "epoch": epoch,
                    "batch_in_epoch": batch_in_epoch,
                    "seed": cfg.seed,
                    "batch_size": cfg.data.batch_size,
                    "world_size": dist.world_size,
                },
                "rng": rng,
                "best": best,
                "swa": swa.state_dict() if swa is not None else None,
            }
            save_checkpoint(path, state)
        _barrier(dist)

    def validate() -> dict | None:
        if eval_loader is None:
            return None
        sync_buffers(model, dist)
        return evaluate(model, eval_loader, dist.device, autocast, tta=hope_cfg.tta, tta_weight=hope_cfg.tta_weight,
                        input_size=model.grid.input_size,
                        all_reduce=torch.distributed.all_reduce if dist.enabled else None)

    # ---- loop
    from tqdm import tqdm

    bar = tqdm(total=total_steps, initial=step, disable=not (cfg.progress and dist.is_main), desc="hope-train")
    last_eval = None
    done_here = 0
    interval = IntervalMeans(dist.device, cfg.data.batch_size * dist.world_size)
    model.train()
    while step < total_steps:
        epoch, start_batch = divmod(step, steps_per_epoch)
        _, loader = _train_loader(cfg, dist, columns, epoch, start_batch, channels)
        for batch in loader:
            lr = lr_at(step, schedule)
            for group in optimizer.param_groups:
                group["lr"] = lr
            samples_log.write({"step": step, "epoch": epoch, "batch": batch["_batch_index"], "scenario_id": batch["scenario_id"]})
            batch = to_device(batch, dist.device)
            if cfg.channels_last:
                batch["input_2d"] = batch["input_2d"].contiguous(memory_format=torch.channels_last)
            with autocast():
                outputs = train_model(batch)
                loss, parts = hope_loss(outputs, batch, hope_cfg)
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
                record = {"step": step, "epoch": epoch, **interval.flush(lambda m: _mean_across_ranks(m, dist)), "lr": lr}
                metrics_log.write(record)
                bar.set_postfix(loss=f"{record['loss']:.4g}", lr=f"{lr:.2e}")

            end_of_main = step == main_steps
            if eval_loader is not None and (end_of_main or (cfg.eval_every and step % cfg.eval_every == 0)):
                last_eval = validate()
                metrics_log.write({"step": step, "event": "eval", **last_eval})
                score = last_eval.get(cfg.best_metric)
                if step <= main_steps and score is not None and (best is None or score > best["score"]):
                    best = {"metric": cfg.best_metric, "score": score, "step": step}
                    checkpoint(run / "best.pt")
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
                checkpoint(ckpt_path)
            if halt_after is not None and done_here >= halt_after:
                bar.close()
                sync_buffers(model, dist)
                return TrainResult(step, ckpt_path, best, last_eval, _all_gather(weights_sha256(model), dist))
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
    _barrier(dist)
    sync_buffers(model, dist)
    hashes = _all_gather(weights_sha256(model), dist)
    metrics_log.write({"step": step, "event": "done", "weights_sha256": hashes, "best": best})
    return TrainResult(step, ckpt_path, best, last_eval, hashes)


def _check_resumable(ckpt: dict, cfg: TrainConfig, dist: DistInfo) -> None:
    data = ckpt["data"]
    for key, now in (("seed", cfg.seed), ("batch_size", cfg.data.batch_size), ("world_size", dist.world_size)):
        if data[key] != now:
            raise ValueError(
                f"cannot resume: the checkpoint was written with {key}={data[key]}, this run has {key}={now}; "
                "the data position would not map onto the same sample order"
            )


def _mean_across_ranks(values: dict[str, float], dist: DistInfo) -> dict[str, float]:
    """The mean over ranks of each value (every rank has the same keys: the loss parts)."""
    if not dist.enabled:
        return values
    keys = sorted(values)
    x = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=dist.device)
    torch.distributed.all_reduce(x)
    x /= dist.world_size
    return dict(zip(keys, x.tolist()))


def _write_json(path: Path, obj: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=str))
    os.replace(tmp, path)
