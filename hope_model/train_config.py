"""hope-train's configuration: TrainConfig and its sections, as RUN/config.json, --config files and checkpoints hold."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from occflow_data.dataclass_dicts import check_known_keys, dataclass_from_dict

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

    variant: str = "swin"  # the registered factory (hope_model.list_models()); it sets use_swin / use_3d
    preset: str = "tiny"
    grid: str | None = None  # if set, the shards must be at this grid preset (Table 2: "challenge", 80 m inputs)
    overrides: dict = field(default_factory=dict)  # HopeConfig fields

    def __post_init__(self) -> None:
        if "variant" in self.overrides:
            raise ValueError("model.overrides sets 'variant', which is no HopeConfig field: choose the factory with "
                             "model.variant (--variant), or set the encoder switches use_swin / use_3d")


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
    check_known_keys(TrainConfig, d, "config")
    kwargs = {}
    for k, v in d.items():
        if k in _SECTIONS:
            v = dataclass_from_dict(_SECTIONS[k], v, f"config section {k!r}")
            if isinstance(v, OptimConfig):
                v.betas = tuple(v.betas)
        kwargs[k] = v
    return TrainConfig(**kwargs)
