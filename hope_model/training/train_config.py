"""hope-train's configuration: TrainConfig and its sections, as RUN/config.json, --config files and checkpoints hold."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from occflow_data.dataclass_dicts import Range, check_known_keys, check_values, dataclass_from_dict

from ..runtime import check_device

PRIMARY_METRIC = "vehicles_flow_warped_occupancy_auc"
DEFAULT_MAX_STEPS = 1000
# The metrics a run can keep its best checkpoint by (higher is better; the flow EPE is not one of them).
BEST_METRICS = ("vehicles_observed_auc", "vehicles_observed_iou", "vehicles_occluded_auc", "vehicles_occluded_iou",
                PRIMARY_METRIC, "vehicles_flow_warped_occupancy_iou")

# The range of every number of a config (docs/BAD_INPUT.md, "Values checked before any work"), far beyond the
# recipes' values; a value outside, of another type (a string for a number, true for a count) or not finite is
# refused with one line naming the key and the value before anything runs.
MAX_COUNT = 10**9  # steps, epochs, samples
POSITIVE = Range(0.0, lo_open=True)
AT_LEAST_0, AT_LEAST_1 = Range(0), Range(1)
COUNT = Range(1, MAX_COUNT)
SEED = Range(0, 2**32 - 1)  # numpy's seed range
DATA_RANGES = {"fraction": Range(0.0, 1.0, lo_open=True), "subset_seed": SEED, "batch_size": Range(1, 65536),
               "num_workers": Range(0, 256), "max_eval_samples": COUNT}
OPTIM_RANGES = {"lr": POSITIVE, "weight_decay": AT_LEAST_0, "betas": Range(0.0, 1.0, hi_open=True),
                "warmup_steps": Range(0, MAX_COUNT), "min_lr": AT_LEAST_0, "grad_clip": AT_LEAST_0}
SWA_RANGES = {"epochs": Range(0, 10**6), "lr": POSITIVE, "snapshots_per_epoch": Range(1, 10**6)}
TRAIN_RANGES = {"max_steps": COUNT, "epochs": Range(1, 10**6), "seed": SEED, "log_every": COUNT,
                "eval_every": Range(0, MAX_COUNT), "ckpt_every": COUNT}


@dataclass
class DataConfig:
    """Where the samples come from and how they batch.

    shards: one dataset directory or a list of them (read as one dataset, `hope_model.training.shards`).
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

    def __post_init__(self) -> None:
        check_values(self, "config data.", DATA_RANGES)
        if isinstance(self.shards, list) and any(not s for s in self.shards):
            raise ValueError(f"config data.shards: {self.shards!r} holds an empty path")


@dataclass
class ModelConfig:
    """What `hope_model.create_model` is called with (the grid comes from the shards)."""

    variant: str = "swin"  # the registered factory (hope_model.list_models()); it sets use_swin / use_3d
    preset: str = "tiny"
    grid: str | None = None  # if set, the shards must be at this grid preset (Table 2: "challenge", 80 m inputs)
    overrides: dict = field(default_factory=dict)  # HopeConfig fields

    def __post_init__(self) -> None:
        from occflow_data.schema.grids import GRID_PRESETS

        from ..model.registry import PRESETS, list_models

        check_values(self, "config model.")
        for name, value, valid in (("variant", self.variant, list_models()), ("preset", self.preset, sorted(PRESETS)),
                                   ("grid", self.grid, [None, *GRID_PRESETS])):
            if value not in valid:
                raise ValueError(f"config model.{name}: {value!r} is not one of {valid}")
        if "variant" in self.overrides:
            raise ValueError("model.overrides sets 'variant', which is no HopeConfig field: choose the factory with "
                             "model.variant (--variant), or set the encoder switches use_swin / use_3d")
        from ..model.registry import model_config

        try:  # every override's type and range (HopeConfig checks them), before any work
            model_config(self.variant, self.preset, self.grid or "paper", **self.overrides)
        except (TypeError, ValueError) as e:
            raise ValueError(f"config model.overrides: {e}") from None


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

    def __post_init__(self) -> None:
        if isinstance(self.betas, list):
            self.betas = tuple(self.betas)
        check_values(self, "config optim.", OPTIM_RANGES)
        if self.min_lr > self.lr:
            raise ValueError(f"config optim.min_lr: {self.min_lr} is above optim.lr ({self.lr}): the cosine ends at "
                             "min_lr")


@dataclass
class SwaConfig:
    """Greedy SWA after the main phase: `epochs` more epochs at `lr`, a snapshot `snapshots_per_epoch` times each."""

    epochs: int = 0
    lr: float = 2.5e-5
    snapshots_per_epoch: int = 4

    def __post_init__(self) -> None:
        check_values(self, "config swa.", SWA_RANGES)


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
        check_values(self, "config ", TRAIN_RANGES)
        if self.max_steps is not None and self.epochs is not None:
            raise ValueError(f"give max_steps ({self.max_steps}) or epochs ({self.epochs}), not both")
        check_device(self.device, "config")
        if self.best_metric not in BEST_METRICS:
            raise ValueError(f"config best_metric: {self.best_metric!r} is not one of {list(BEST_METRICS)}")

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
    if not isinstance(d, dict):
        raise ValueError(f"a config is an object of TrainConfig sections, not {type(d).__name__}")
    check_known_keys(TrainConfig, d, "config")
    kwargs = {}
    for k, v in d.items():
        if k in _SECTIONS:
            if not isinstance(v, dict):
                raise ValueError(f"config {k}: {type(v).__name__} is not an object of {_SECTIONS[k].__name__} fields")
            v = dataclass_from_dict(_SECTIONS[k], v, f"config section {k!r}")
        kwargs[k] = v
    return TrainConfig(**kwargs)
