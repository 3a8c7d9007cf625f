"""Numbers defined once: grid presets, channel tables, the sample schema and what each value means."""

from .channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .fields import GROUND_TRUTH, MANIFEST_FIELDS, Field, describe_dataset, sample_field
from .grids import CHALLENGE, GRID_PRESETS, PAPER, GridPreset, get_grid
from .info import DatasetInfo
from .sample import GT_CLASSES, GT_FIELDS, SCHEMA_VERSION, check_sample, gt_key, has_ground_truth, sample_keys

__all__ = [
    "CHALLENGE",
    "GRID_PRESETS",
    "GROUND_TRUTH",
    "GT_CLASSES",
    "GT_FIELDS",
    "INPUT_2D_CHANNELS",
    "INPUT_3D_FEATURES",
    "MANIFEST_FIELDS",
    "PAPER",
    "SCHEMA_VERSION",
    "DatasetInfo",
    "Field",
    "GridPreset",
    "check_sample",
    "describe_dataset",
    "get_grid",
    "gt_key",
    "has_ground_truth",
    "sample_field",
    "sample_keys",
]
