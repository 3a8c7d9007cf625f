"""hope-predict: challenge submission files from one checkpoint or an ensemble, with optional TTA and pictures.

Each checkpoint brings its own model settings (`model_args`, the HopeConfig it was trained with); the dataset's
grid preset must match every model's. Samples stream through in manifest order, `batch_size` at a time; per
batch every model predicts (with test-time augmentation when `tta` or its config asks, see `hope_model.tta`), the
predictions are averaged with the ensemble weights (`hope_model.ensemble`), and each scenario's arrays go to
`occflow_data.metrics.submission.write_submission_files`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Subset

from occflow_data.errors import SchemaMismatchError
from occflow_data.schema import gt_key
from occflow_data.schema.grids import get_grid
from occflow_data.torch_adapters import ShardDataset, collate_samples, to_device

from . import ensemble as ens
from . import tta as tta_mod
from .checkpoint import load_checkpoint
from .train import dataset_grid

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PredictConfig:
    """Options of hope-predict.

    Fields:
        checkpoints: one or more checkpoint files (several: an ensemble).
        shards: rasterized test dataset directory.
        out: directory for the submission files.
        tta: test-time augmentation for every model (also on where a checkpoint's config has tta=True).
        scenario_ids_file: text file of scenario ids (one per line) to predict and submit; None = all.
        weights: ensemble weights, one per checkpoint (normalized); None = equal.
        num_shards: submission files to write; None = one per dataset shard.
        render_dir: also draw PNGs per waypoint and a GIF for the first `render_limit` scenarios.
        submission: fields of SubmissionInfo (account_name, unique_method_name, authors, ...).
    """

    checkpoints: tuple[str, ...]
    shards: str
    out: str
    tta: bool = False
    scenario_ids_file: str | None = None
    weights: tuple[float, ...] | None = None
    device: str = "auto"
    batch_size: int = 2
    num_workers: int = 0
    num_shards: int | None = None
    render_dir: str | None = None
    render_limit: int = 4
    amp: bool = False
    progress: bool = True
    submission: dict = field(default_factory=dict)


@dataclass
class LoadedModel:
    """A model rebuilt from its checkpoint, in eval mode."""

    path: Path
    model: nn.Module
    model_args: dict
    hope_cfg: object


def load_model(path: str | Path, device: torch.device | str = "cpu") -> LoadedModel:
    """Rebuild the model a checkpoint was trained as (its stored model_args) and load its weights."""
    from .registry import create_model, model_config, without_pretrained

    ckpt = load_checkpoint(path)
    args = without_pretrained(ckpt["model_args"])  # the weights are the checkpoint's: no pretrained file is read
    model = create_model(**args)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as e:
        raise ValueError(
            f"{path}: its weights do not fit the model {args} builds with this code version "
            f"(written by another hope_model version, {ckpt.get('code_version', 'unknown')}?): {' '.join(str(e).split())[:400]}"
        ) from e
    model.to(device).eval()
    return LoadedModel(Path(path), model, args, model_config(**args))


def _manifest_ids(shards: str | Path) -> list[str]:
    from occflow_data.storage import read_manifest

    return [str(s) for s in read_manifest(Path(shards)).column("scenario_id").to_pylist()]


def predict_batches(
    models: list[LoadedModel], batch: dict, weights: list[float] | None, tta: bool, input_size: int
) -> dict[str, torch.Tensor]:
    """Ensemble prediction of one batch (already on the models' device): probabilities and flows [B, 8, H, W(, 2)]."""
    preds = []
    for m in models:
        use_tta = tta or bool(getattr(m.hope_cfg, "tta", False))
        weight = float(getattr(m.hope_cfg, "tta_weight", tta_mod.TTA_FLOW_WEIGHT))
        preds.append(tta_mod.predict(m.model, batch, tta=use_tta, input_size=input_size, weight=weight))
    return preds[0] if len(preds) == 1 and weights is None else ens.ensemble(preds, weights)


def iter_predictions(cfg: PredictConfig, models: list[LoadedModel], device: torch.device) -> Iterator[tuple[str, dict, dict | None]]:
    """(scenario_id, prediction arrays [8, ...], truth arrays or None) for every selected scenario, in order."""
    from tqdm import tqdm

    grid = get_grid(models[0].model_args["grid"])
    columns = ["scenario_id", "input_2d"]
    if any(m.hope_cfg.use_3d for m in models):
        columns += ["input_3d_coords", "input_3d_feats"]
    truth_keys = ("observed_occupancy", "occluded_occupancy", "flow")
    if cfg.render_dir:
        columns += [gt_key("vehicles", f) for f in truth_keys]
    packed = ["input_2d", "input_3d"] + [c for c in columns if c.startswith("gt_")]  # made dense by to_device
    ds = ShardDataset(cfg.shards, columns=columns, packed=packed)
    rows = list(range(len(ds)))
    if cfg.scenario_ids_file:
        from occflow_data.metrics.submission import read_scenario_ids

        wanted = set(read_scenario_ids(Path(cfg.scenario_ids_file)))
        rows = [i for i, sid in enumerate(_manifest_ids(cfg.shards)) if sid in wanted]
    loader = DataLoader(
        Subset(ds, rows), batch_size=cfg.batch_size, shuffle=False, num_workers=cfg.num_workers,
        collate_fn=collate_samples, pin_memory=device.type == "cuda",
    )
    amp = cfg.amp and device.type == "cuda"
    weights = list(cfg.weights) if cfg.weights is not None else None
    with tqdm(total=len(rows), disable=not cfg.progress, desc="hope-predict", unit="scenario") as bar:
        for batch in loader:
            batch = to_device(batch, device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                pred = predict_batches(models, batch, weights, cfg.tta, grid.input_size)
            pred = {k: v.float().cpu().numpy() for k, v in pred.items()}
            truth = None
            if cfg.render_dir:
                truth = {f: batch[gt_key("vehicles", f)].cpu().numpy() for f in truth_keys}
            for b, sid in enumerate(batch["scenario_id"]):
                yield sid, {k: v[b] for k, v in pred.items()}, None if truth is None else {k: v[b] for k, v in truth.items()}
            bar.update(len(batch["scenario_id"]))


def predict(cfg: PredictConfig) -> list[Path]:
    """Write the submission files of `cfg.checkpoints` on `cfg.shards` into `cfg.out`; returns their paths.

    Raises:
        SchemaMismatchError: a checkpoint's grid preset differs from the dataset's (or the schema version does).
        ValueError: bad weights.
    """
    from occflow_data.metrics.submission import (
        ScenarioPredictionArrays,
        SubmissionInfo,
        read_scenario_ids,
        write_submission_files,
    )
    from occflow_data.storage import open_dataset

    if not cfg.checkpoints:
        raise ValueError("hope-predict needs at least one --checkpoint")
    weights = ens.normalized_weights(cfg.weights, len(cfg.checkpoints)) if cfg.weights is not None else None
    device = torch.device("cuda" if cfg.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if cfg.device == "auto" else cfg.device))
    grid = dataset_grid(cfg.shards)
    models = [load_model(p, device) for p in cfg.checkpoints]
    for m in models:
        if m.model_args["grid"] != grid:
            raise SchemaMismatchError(
                f"checkpoint {m.path} is a model for grid preset {m.model_args['grid']!r}, the dataset is at {grid!r}",
                path=str(Path(cfg.shards) / "metadata.json"),
            )
    cfg = PredictConfig(**{**cfg.__dict__, "weights": None if weights is None else tuple(weights)})
    num_shards = cfg.num_shards or max(1, len(open_dataset(cfg.shards).shards))
    scenario_ids = read_scenario_ids(Path(cfg.scenario_ids_file)) if cfg.scenario_ids_file else None
    rendered = 0

    def arrays() -> Iterator:
        nonlocal rendered
        for sid, pred, truth in iter_predictions(cfg, models, device):
            if cfg.render_dir and rendered < cfg.render_limit:
                from .render import save_prediction_pictures

                save_prediction_pictures(cfg.render_dir, sid, pred, truth)
                rendered += 1
            yield ScenarioPredictionArrays(
                scenario_id=sid,
                observed_occupancy=np.asarray(pred["observed_occupancy"], np.float32),
                occluded_occupancy=np.asarray(pred["occluded_occupancy"], np.float32),
                flow=np.asarray(pred["flow"], np.float32),
            )

    info = SubmissionInfo(**_submission_defaults(cfg, models))
    return write_submission_files(Path(cfg.out), arrays(), info, num_shards, scenario_ids=scenario_ids)


def _submission_defaults(cfg: PredictConfig, models: list[LoadedModel]) -> dict:
    """SubmissionInfo fields: what the models tell (name, size, pretraining), placeholders, then cfg.submission."""
    n_params = sum(sum(p.numel() for p in m.model.parameters()) for m in models)
    variants = "+".join(f"{m.model_args['variant']}-{m.model_args['preset']}" for m in models)
    pretrained = sorted({str(getattr(m.hope_cfg, name)) for m in models
                         for name in ("regnet_pretrained_file", "swin_pretrained_file") if getattr(m.hope_cfg, name)})
    tta = cfg.tta or any(getattr(m.hope_cfg, "tta", False) for m in models)
    d = {
        "account_name": "unset",
        "unique_method_name": f"HOPE-{variants}{'-TTA' if tta else ''}",
        "authors": ("unset",),
        "affiliation": "unset",
        "description": f"HOPE occupancy-flow model ({len(models)} checkpoint(s): {variants}{', TTA' if tta else ''})",
        "method_link": "unset",
        "uses_lidar_data": False,
        "uses_camera_data": False,
        "uses_public_model_pretraining": bool(pretrained),
        "num_model_parameters": f"{n_params / 1e6:.2f}M",
        "public_model_names": tuple(pretrained),
    }
    d.update({k: v for k, v in cfg.submission.items() if v not in (None, "", ())})
    return d
