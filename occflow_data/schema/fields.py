"""What every sample key, ground-truth array and manifest column means, with units, as data (metadata.json, SCHEMA.md).

Defined once here; `describe_dataset` is the one call that puts it into a dataset's metadata.json, and
`scripts/make_schema_docs.py` writes the tables of docs/SCHEMA.md from it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .grids import (
    OUTPUT_PIXELS_PER_METER,
    OUTPUT_SIZE,
    SDC_COL,
    SDC_ROW,
    GridPreset,
)
from .sample import GT_FIELDS, gt_key, sample_keys
from .timeline import WOMD, Timeline

STEPS_PER_SECOND = WOMD.steps_per_second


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
_SCENARIO_ID_FIELDS = {"av2": Field("", "Argoverse 2 scenario id (a UUID)")}


def input_fields(timeline: Timeline = WOMD) -> dict[str, Field]:
    """The sample keys besides ground truth, documented for a dataset of `timeline`."""
    if timeline.name not in _SCENARIO_ID_FIELDS:
        return INPUT_FIELDS
    return {**INPUT_FIELDS, "scenario_id": _SCENARIO_ID_FIELDS[timeline.name]}


def _steps_text(timeline: Timeline) -> str:
    """The input steps as the documents write them: "0..10" (WOMD), "39..49" (Argoverse 2)."""
    sl = timeline.input_steps
    return f"{sl.start}..{sl.stop - 1}"


def _seen_at(timeline: Timeline) -> str:
    """Which steps make an agent observed: WOMD's history is all input; Argoverse 2's is longer than the input."""
    return "history" if timeline.input_steps.start == 0 else "input"


def gt_field_docs(timeline: Timeline = WOMD) -> dict[str, Field]:
    """Ground-truth arrays, per agent class c: gt_{c}_{field}; waypoint k is (k + 1) s after the current step."""
    cur, every = timeline.current_step, timeline.steps_per_waypoint
    step = _seen_at(timeline)
    return {
        "observed_occupancy": Field(
            "1", f"cells covered at waypoint k by agents of the class seen at some {step} step "
            f"({_steps_text(timeline)})",
            values="{0, 1}", axes=_WAYPOINT_AXES),
        "occluded_occupancy": Field(
            "1", f"cells covered at waypoint k by agents of the class seen at no {step} step (they appear later)",
            values="{0, 1}", axes=_WAYPOINT_AXES),
        "flow_origin_occupancy": Field(
            "1", f"cells covered by every agent of the class 1 s before waypoint k (step {cur} + {every}k): what the "
            "flow warps", values="{0, 1}", axes=_WAYPOINT_AXES),
        "flow": Field(
            "output cells", "backward flow: from a cell occupied at waypoint k to where the same agent points were 1 s "
            "earlier, (dx, dy) = (+col, +row), mean over the points in the cell; 0 where no agent is",
            axes=_WAYPOINT_AXES + ("dx|dy",)),
    }


GT_FIELD_DOCS: dict[str, Field] = gt_field_docs(WOMD)


def _number(x: float) -> int | float:
    return int(x) if float(x).is_integer() else x


def ground_truth_doc(timeline: Timeline = WOMD) -> dict:
    """The semantics a model needs to read the ground truth right, as structured fields, for `timeline`."""
    k = timeline.num_waypoints
    steps = _steps_text(timeline)
    return {
        "classes_key": "gt_<class>_<field>",
        "waypoints": {
            "count": k,
            "index": f"k = 0..{k - 1} along axis 0",
            "seconds_after_current": [_number((j + 1) * timeline.seconds_per_waypoint) for j in range(k)],
            "step": timeline.waypoint_steps,
            "current_step": timeline.current_step,
            "steps_per_second": timeline.steps_per_second,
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
            "horizon_s": timeline.steps_per_waypoint / timeline.steps_per_second,
            "motion": "the agent moved by (-dx, -dy) cells in the second before waypoint k",
            "empty_cells": "(0, 0)",
        },
        "occupancy": {
            "observed": f"agent valid at one or more {_seen_at(timeline)} steps {steps}",
            "occluded": f"agent valid at none of the {_seen_at(timeline)} steps {steps}",
            "sampling": "each box sampled on 48 x 16 interior points, each point rounded to its cell",
        },
    }


GROUND_TRUTH: dict = ground_truth_doc(WOMD)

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


# What the columns hold in an Argoverse 2 dataset, where they differ, and its extra column.
AV2_MANIFEST_FIELDS: dict[str, Field] = {
    "scenario_id": Field("", "Argoverse 2 scenario id"),
    "source_file": Field("", "the scenario's parquet file (scenario_<id>.parquet in its scenario directory)"),
    "source_record": Field("count", "position of the scenario directory among those its rasterize task read "
                                    "(sorted paths), from 0"),
    "source_offset": Field("bytes", "0 (a scenario directory holds one scene)"),
    "num_waypoints": Field("count", "ground-truth waypoints of the sample's dataset (Argoverse 2: 6, one a second); "
                                    "the column is absent in WOMD datasets, whose samples have 8"),
}


def sample_field(key: str, timeline: Timeline = WOMD) -> Field:
    """The documentation of sample key `key` (e.g. 'input_2d', 'gt_vehicles_flow'); KeyError if unknown."""
    fields = input_fields(timeline)
    if key in fields:
        return fields[key]
    for f in GT_FIELDS:
        if key.startswith("gt_") and key.endswith("_" + f):
            return gt_field_docs(timeline)[f]
    raise KeyError(f"no documentation for sample key {key!r}")


def describe_sample_keys(grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict[str, dict]:
    """Every sample key at `grid`: dtype, shape (null = varies) and its Field (units, meaning, values, axes)."""
    return {name: {"dtype": ks.dtype, "shape": list(ks.shape), **sample_field(name, grid.timeline).to_dict()}
            for name, ks in sample_keys(grid, gt_classes).items()}


def manifest_fields(timeline: Timeline = WOMD) -> dict[str, Field]:
    """Columns of manifest.parquet for a dataset of `timeline` (Argoverse 2 rows name scenario directories)."""
    if timeline == WOMD:
        return MANIFEST_FIELDS
    return {**MANIFEST_FIELDS, **AV2_MANIFEST_FIELDS}


def describe_dataset(grid: GridPreset, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict:
    """The metadata.json sections that say what the data means: sample keys, ground truth, manifest columns."""
    return {
        "sample_keys": describe_sample_keys(grid, gt_classes),
        "ground_truth": ground_truth_doc(grid.timeline),
        "manifest_columns": {name: f.to_dict() for name, f in manifest_fields(grid.timeline).items()},
    }


def gt_keys(agent_class: str = "vehicles") -> tuple[str, ...]:
    """The ground-truth sample keys of one class, in GT_FIELDS order."""
    return tuple(gt_key(agent_class, f) for f in GT_FIELDS)
