"""metadata.json: what a dataset directory holds (schema version, grid numbers, channels, encoding, counts).

The rasterizer's part of it (raster.raster_metadata) is passed in: dataset.writer.dataset_metadata joins the two."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from .._version import __version__
from ..atomic import write_text_atomic
from ..errors import NoGroundTruthError, SchemaMismatchError
from ..format.arrays import encoding_metadata
from ..format.budget import load_metadata
from ..format.budget import read_dataset_metadata as read_local_metadata
from ..schema import SCHEMA_VERSION, GridPreset, describe_dataset
from ..schema.grids import grid_from_metadata
from ..schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from ..schema.info import DatasetInfo, has_ground_truth_from_metadata
from ..storage.formats import FORMATS
from .names import METADATA_NAME, SHARDS_DIR



def metadata_document(fmt: str, grid: GridPreset, raster_meta: Mapping, counts: dict | None = None,
                      **extra) -> dict:
    """The full metadata document of a dataset of `fmt` shards at `grid` whose samples the rasterizer described
    with `raster_meta` (raster.raster_metadata: versions, grid, raster config, keys, conventions), assembled here
    and only here (dataset.writer.dataset_metadata, so rasterize, write_dataset and the benchmarks say the same).

    Args:
        counts: the counts section (samples, shards, ...).
        extra: keys merged last.
    """
    gt_classes = list(raster_meta["raster_config"]["gt_classes"])
    meta = {
        # schema and code version, grid, raster config, channels, keys and conventions of the samples
        **raster_meta,
        "format": fmt,
        "channels": {"input_2d": list(INPUT_2D_CHANNELS), "input_3d_features": list(INPUT_3D_FEATURES)},
        "gt_classes": gt_classes,
        "encoding": encoding_metadata(),
        "counts": counts or {},
        # units and meaning of every key, the GT, manifest columns; an input-only dataset lists no gt_* key
        **describe_dataset(grid, tuple(gt_classes) if raster_meta["has_ground_truth"] else ()),
    }
    meta.update(extra)
    return meta


def write_dataset_metadata(out_dir: Path, meta: dict) -> Path:
    """Write `out_dir/metadata.json` atomically; schema_version, code_version and encoding are filled in if absent."""
    if meta.get("format") not in FORMATS:
        raise ValueError(f"metadata format {meta.get('format')!r} must be one of {FORMATS}")
    doc = {"schema_version": SCHEMA_VERSION, "code_version": __version__, "encoding": encoding_metadata(), **meta}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if doc["format"] == "zarr":  # the directory and shards/ as zarr groups: zarr.open_group(out_dir) lists the shards
        from ..storage.zarr_shard import write_group_json

        write_group_json(out_dir, {"occflow_dataset": {"schema_version": doc["schema_version"], "doc": METADATA_NAME}})
        write_group_json(out_dir / SHARDS_DIR)
    path = out_dir / METADATA_NAME
    return write_text_atomic(path, json.dumps(doc, indent=1, sort_keys=True, allow_nan=False))


def dataset_info(path: str | Path) -> DatasetInfo:
    """The grid, input_2d channel names and ground-truth classes of a dataset directory (its metadata.json), as a
    `occflow_data.schema.DatasetInfo`: e.g. `dataset_info("ds").channels("vehicle_occupancy_t*", "road_all")`."""
    return DatasetInfo.from_metadata(read_dataset_metadata(path))


def _metadata_path(directory: str | Path) -> Path | str:
    """DIR/metadata.json, or PREFIX/metadata.json of a dataset in an object store (a URL stays a str)."""
    from ..urls import is_url

    if is_url(str(directory)):
        return f"{str(directory).rstrip('/')}/{METADATA_NAME}"
    return Path(directory) / METADATA_NAME


def read_dataset_metadata(directory: Path | str) -> dict:
    """The metadata document of a dataset directory (or a dataset prefix URL); ShardError if missing or not JSON."""
    from .. import urls

    path = _metadata_path(directory)
    if not isinstance(path, str):
        return read_local_metadata(directory)
    return load_metadata(lambda: urls.read_whole(path), path, (urls.ObjectNotFoundError,))


def check_schema_version(meta: dict, path: Path) -> None:
    """SchemaMismatchError unless the dataset was written with this code's schema version."""
    got = meta.get("schema_version")
    if got != SCHEMA_VERSION:
        raise SchemaMismatchError(
            f"dataset has schema version {got!r}, this code reads version {SCHEMA_VERSION}; re-rasterize it", path
        )


def dataset_grid(directory: str | Path) -> str:
    """The grid preset name of a dataset directory, read from its metadata.json.

    Raises:
        ShardError: no readable metadata.json.
        SchemaMismatchError: another schema version, or metadata that names no grid preset.
    """
    meta = read_dataset_metadata(directory)
    where = _metadata_path(directory)
    check_schema_version(meta, where)
    grid = meta.get("grid")
    name = grid.get("name") if isinstance(grid, dict) else grid
    if not isinstance(name, str):
        raise SchemaMismatchError("metadata.json names no grid preset", where)
    return name


def dataset_grid_preset(directory: str | Path) -> GridPreset:
    """The grid preset of a dataset directory, with its timeline (`.num_waypoints`: 8 for WOMD, 6 for Argoverse 2).

    Raises:
        ShardError: no readable metadata.json.
        SchemaMismatchError: another schema version, or a grid section this code cannot read.
    """
    meta = read_dataset_metadata(directory)
    where = _metadata_path(directory)
    check_schema_version(meta, where)
    try:
        return grid_from_metadata(meta)
    except ValueError as e:
        raise SchemaMismatchError(f"metadata.json: {e}", where) from None


def check_grid(directory: str | Path, expected: str, what: str) -> None:
    """SchemaMismatchError unless the dataset at `directory` is at grid preset `expected` (e.g. a model's)."""
    grid = dataset_grid(directory)
    if grid != expected:
        raise SchemaMismatchError(
            f"dataset is at grid preset {grid!r} but {what} is at {expected!r}; use shards of the same preset",
            _metadata_path(directory),
        )


def check_waypoints(directories, expected: int, what: str = "the model") -> None:
    """SchemaMismatchError unless every dataset directory's ground truth has `expected` waypoints (e.g. a model's)."""
    for d in [directories] if isinstance(directories, (str, Path)) else directories:
        got = dataset_grid_preset(d).num_waypoints
        if got != expected:
            raise SchemaMismatchError(f"dataset has {got} waypoints but {what} predicts {expected}; use a dataset "
                                      "of the same timeline", _metadata_path(d))


def require_ground_truth(directory: Path, what: str) -> None:
    """Raise NoGroundTruthError (one line, naming the dataset) unless the dataset has ground truth.

    Args:
        directory: a dataset directory.
        what: what needs it, e.g. "occflow-data evaluate", for the message.
    """
    path = _metadata_path(directory)
    meta = read_dataset_metadata(directory)
    if not has_ground_truth_from_metadata(meta):
        raise NoGroundTruthError(
            f"this dataset has no ground truth (rasterized from test-split records, which have no future); "
            f"{what} needs a dataset rasterized from training or validation records", path)
