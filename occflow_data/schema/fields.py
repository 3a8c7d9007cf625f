"""What every sample key, ground-truth array and manifest column means, with units, as data (metadata.json, SCHEMA.md).

Defined once here; `describe_dataset` is the one call that puts it into a dataset's metadata.json, and
`scripts/make_schema_docs.py` writes the tables of docs/SCHEMA.md from it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .grids import (
    CURRENT_STEP,
    NUM_WAYPOINTS,
    OUTPUT_PIXELS_PER_METER,
    OUTPUT_SIZE,
    SDC_COL,
    SDC_ROW,
    STEPS_PER_WAYPOINT,
    GridPreset,
)
from .sample import GT_FIELDS, gt_key, sample_keys

STEPS_PER_SECOND = 10


@dataclass(frozen=True)
class Field:
    """One documented value.

    units: "m", "m/s", "rad", "output cells", "bytes", "count", "1" (a 0/1 flag or probability), "" (text, ids).
    values: the set or range the values take, when it is narrower than the dtype's.
    axes: names of the array axes, in order.
    """

    units: str
    meaning: str
    values: str | None = None
    axes: tuple[str, ...] | None = None

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items() if v is not None}


_WAYPOINT_AXES = ("waypoint", "row", "col")

# The sample keys besides ground truth.
INPUT_FIELDS: dict[str, Field] = {
    "scenario_id": Field("", "WOMD scenario id (16 hex digits in WOMD)"),
    "sdc_pose": Field("m, m, m, rad", "x, y, z and yaw of the SDC at the current step, world frame",
                      axes=("x|y|z|yaw",)),
    "input_2d": Field("per channel: metadata channels.input_2d",
                      "the 98-channel 2D input on the input grid, physical units, never clipped",
                      axes=("channel", "row", "col")),
    "input_3d_coords": Field("input pixels, history steps", "(t, row, col) of every non-empty voxel, sorted; t = 0..10",
                             axes=("voxel", "t|row|col")),
    "input_3d_feats": Field("1", "vehicle, pedestrian, cyclist occupancy; road centre, road edge, other road",
                            values="{0, 1}", axes=("voxel", "feature")),
}

# Ground-truth arrays, per agent class c: gt_{c}_{field}. Waypoint k = 0..7 is (k + 1) s after the current step.
GT_FIELD_DOCS: dict[str, Field] = {
    "observed_occupancy": Field(
        "1", "cells covered at waypoint k by agents of the class seen at some history step (0..10)",
        values="{0, 1}", axes=_WAYPOINT_AXES),
    "occluded_occupancy": Field(
        "1", "cells covered at waypoint k by agents of the class seen at no history step (they appear later)",
        values="{0, 1}", axes=_WAYPOINT_AXES),
    "flow_origin_occupancy": Field(
        "1", "cells covered by every agent of the class 1 s before waypoint k (step 10 + 10k): what the flow warps",
        values="{0, 1}", axes=_WAYPOINT_AXES),
    "flow": Field(
        "output cells", "backward flow: from a cell occupied at waypoint k to where the same agent points were 1 s "
        "earlier, (dx, dy) = (+col, +row), mean over the points in the cell; 0 where no agent is",
        axes=_WAYPOINT_AXES + ("dx|dy",)),
}

# The semantics a model needs to read the ground truth right, as structured fields.
GROUND_TRUTH: dict = {
    "classes_key": "gt_<class>_<field>",
    "waypoints": {
        "count": NUM_WAYPOINTS,
        "index": "k = 0..7 along axis 0",
        "seconds_after_current": [k + 1 for k in range(NUM_WAYPOINTS)],
        "step": [CURRENT_STEP + STEPS_PER_WAYPOINT * (k + 1) for k in range(NUM_WAYPOINTS)],
        "current_step": CURRENT_STEP,
        "steps_per_second": STEPS_PER_SECOND,
    },
    "grid": {
        "size": [OUTPUT_SIZE, OUTPUT_SIZE],
        "axes": ["row", "col"],
        "row": "down = backwards (-y' of the SDC frame)",
        "col": "right (+x' of the SDC frame)",
        "cells_per_meter": OUTPUT_PIXELS_PER_METER,
        "meters_per_cell": 1.0 / OUTPUT_PIXELS_PER_METER,
        "sdc_cell": {"row": SDC_ROW, "col": SDC_COL},
        "sdc_heading": "up (-row)",
    },
    "flow": {
        "units": "output cells",
        "meters_per_unit": 1.0 / OUTPUT_PIXELS_PER_METER,
        "components": ["dx", "dy"],
        "dx": "columns, + = right (+x')",
        "dy": "rows, + = down (-y')",
        "direction": "backward: from the position at waypoint k to the position 1 s earlier",
        "horizon_s": STEPS_PER_WAYPOINT / STEPS_PER_SECOND,
        "motion": "the agent moved by (-dx, -dy) cells in the second before waypoint k",
        "empty_cells": "(0, 0)",
    },
    "occupancy": {
        "observed": "agent valid at one or more history steps 0..10",
        "occluded": "agent valid at none of the history steps 0..10",
        "sampling": "each box sampled on 48 x 16 interior points, each point rounded to its cell",
    },
}

# Columns of manifest.parquet (one row per sample).
MANIFEST_FIELDS: dict[str, Field] = {
    "scenario_id": Field("", "WOMD scenario id"),
    "source_file": Field("", "WOMD file the scene was read from"),
    "source_record": Field("count", "record number of the scene in source_file, from 0"),
    "source_offset": Field("bytes", "byte offset of the record in source_file"),
    "shard": Field("", "shard path relative to the dataset directory, e.g. shards/t-0.zarr"),
    "index_in_shard": Field("count", "position of the sample in its shard, from 0"),
    "byte_size": Field("bytes", "encoded size of the sample (its members together)"),
    "checksum": Field("", "CRC-32C of the sample's members concatenated in member order"),
    "num_agents": Field("count", "distinct agents drawn at the current step of input_2d (vehicles, pedestrians and "
                                 "cyclists inside the input grid); -1 without input_2d"),
    "num_voxels": Field("count", "non-empty voxels of the 3D input; -1 without it"),
    "has_ground_truth": Field("", "the sample carries gt_* keys (false: test split, inputs only)"),
    "member_names": Field("", "the sample's members, in order (docs/ENCODING.md)"),
    "member_files": Field("", "the file of each member, relative to the dataset directory (a zarr chunk, or the tar)"),
    "member_offsets": Field("bytes", "where each member's bytes start in its file"),
    "member_sizes": Field("bytes", "byte size of each member"),
    "member_checksums": Field("", "CRC-32C of each member"),
    "shard_files": Field("", "JSON [[path relative to the shards directory, bytes, CRC-32C], ...] of the shard's "
                             "files"),
}


def sample_field(key: str) -> Field:
    """The documentation of sample key `key` (e.g. 'input_2d', 'gt_vehicles_flow'); KeyError if unknown."""
    if key in INPUT_FIELDS:
        return INPUT_FIELDS[key]
    for f in GT_FIELDS:
        if key.startswith("gt_") and key.endswith("_" + f):
            return GT_FIELD_DOCS[f]
    raise KeyError(f"no documentation for sample key {key!r}")


def describe_sample_keys(grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict[str, dict]:
    """Every sample key at `grid`: dtype, shape (null = varies) and its Field (units, meaning, values, axes)."""
    return {name: {"dtype": ks.dtype, "shape": list(ks.shape), **sample_field(name).to_dict()}
            for name, ks in sample_keys(grid, gt_classes).items()}


def describe_dataset(grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict:
    """The metadata.json sections that say what the data means: sample keys, ground truth, manifest columns."""
    return {
        "sample_keys": describe_sample_keys(grid, gt_classes),
        "ground_truth": GROUND_TRUTH,
        "manifest_columns": {name: f.to_dict() for name, f in MANIFEST_FIELDS.items()},
    }


def gt_keys(agent_class: str = "vehicles") -> tuple[str, ...]:
    """The ground-truth sample keys of one class, in GT_FIELDS order."""
    return tuple(gt_key(agent_class, f) for f in GT_FIELDS)
