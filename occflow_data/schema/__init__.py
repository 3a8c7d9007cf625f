"""Numbers defined once: grid presets, channel tables and the sample schema."""

from .channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .grids import CHALLENGE, GRID_PRESETS, PAPER, GridPreset, get_grid
from .sample import GT_CLASSES, GT_FIELDS, SCHEMA_VERSION, check_sample, gt_key, has_ground_truth, sample_keys

__all__ = [
    "CHALLENGE",
    "GRID_PRESETS",
    "GT_CLASSES",
    "GT_FIELDS",
    "INPUT_2D_CHANNELS",
    "INPUT_3D_FEATURES",
    "PAPER",
    "SCHEMA_VERSION",
    "GridPreset",
    "check_sample",
    "get_grid",
    "gt_key",
    "has_ground_truth",
    "sample_keys",
]
