"""The sample schema every shard format stores and every reader yields (SPEC §5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .grids import OUTPUT_SIZE, GridPreset

SCHEMA_VERSION = 2

GT_CLASSES = ("vehicles", "pedestrians", "cyclists")
GT_FIELDS = ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")


def gt_key(agent_class: str, what: str) -> str:
    """Sample key of one ground-truth array, e.g. gt_key('vehicles', 'flow') == 'gt_vehicles_flow'."""
    if agent_class not in GT_CLASSES or what not in GT_FIELDS:
        raise ValueError(f"unknown ground truth {agent_class!r}/{what!r}; classes {GT_CLASSES}, fields {GT_FIELDS}")
    return f"gt_{agent_class}_{what}"


def has_ground_truth(sample: dict) -> bool:
    """Whether a sample carries ground truth (any gt_* key); test-split samples carry only the inputs."""
    return any(k.startswith("gt_") for k in sample)


@dataclass(frozen=True)
class KeySpec:
    """dtype and shape of one sample key; None in a shape = varies per sample."""

    name: str
    dtype: str
    shape: tuple


def sample_keys(grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict[str, KeySpec]:
    """Every key of a sample at `grid` with ground truth for `gt_classes`, with its dtype and shape (the gt_* arrays
    have grid.num_waypoints waypoints: the timeline of the preset's dataset)."""
    h = w = grid.input_size
    keys = [
        KeySpec("scenario_id", "str", ()),
        KeySpec("sdc_pose", "float64", (4,)),
        KeySpec("input_2d", "float32", (len(INPUT_2D_CHANNELS), h, w)),
        KeySpec("input_3d_coords", "int32", (None, 3)),
        KeySpec("input_3d_feats", "float32", (None, len(INPUT_3D_FEATURES))),
    ]
    for c in gt_classes:
        for f in GT_FIELDS:
            shape = (grid.num_waypoints, OUTPUT_SIZE, OUTPUT_SIZE) + ((2,) if f == "flow" else ())
            keys.append(KeySpec(gt_key(c, f), "float32", shape))
    return {k.name: k for k in keys}


def check_sample(sample: dict, grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> None:
    """Raise ValueError naming the key if `sample` does not follow the schema; gt_classes () = an input-only
    sample, which must hold no gt_* key."""
    spec = sample_keys(grid, gt_classes)
    missing = sorted(set(spec) - set(sample))
    if missing:
        raise ValueError(f"sample lacks keys {missing}")
    if not gt_classes and has_ground_truth(sample):
        raise ValueError(f"input-only sample holds ground truth {sorted(k for k in sample if k.startswith('gt_'))}")
    for name, ks in spec.items():
        v = sample[name]
        if ks.dtype == "str":
            if not isinstance(v, str):
                raise ValueError(f"{name} must be str, got {type(v).__name__}")
            continue
        if not isinstance(v, np.ndarray) or v.dtype != np.dtype(ks.dtype):
            raise ValueError(f"{name} must be a {ks.dtype} array, got {getattr(v, 'dtype', type(v).__name__)}")
        if len(v.shape) != len(ks.shape) or any(s is not None and s != a for s, a in zip(ks.shape, v.shape)):
            raise ValueError(f"{name} must have shape {ks.shape}, got {v.shape}")
