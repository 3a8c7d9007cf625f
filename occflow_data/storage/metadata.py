"""metadata.json: what a dataset directory holds (schema version, grid numbers, channels, encoding, counts)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from .._version import __version__
from ..atomic import write_text_atomic
from ..errors import NoGroundTruthError, SchemaMismatchError, ShardError
from ..raster.config import RasterConfig
from ..raster.sample import raster_metadata
from ..schema import GT_CLASSES, SCHEMA_VERSION, GridPreset, describe_dataset
from ..schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .encoding import encoding_metadata
from .names import METADATA_NAME, SHARDS_DIR



def dataset_metadata(fmt: str, grid: GridPreset, raster_config: RasterConfig | Mapping | None = None,
                     counts: dict | None = None, has_ground_truth: bool = True, **extra) -> dict:
    """The full metadata document of a dataset of `fmt` shards at `grid`, assembled here and only here (rasterize,
    write_dataset and the benchmarks all call it, so every writer's metadata.json says the same).

    Args:
        raster_config: the samples' RasterConfig, or its to_metadata() dict (missing keys: the defaults).
        counts: the counts section (samples, shards, ...).
        has_ground_truth: False for input-only samples (the test split): no gt_* key is listed.
        extra: keys merged last.
    """
    config = _raster_config(raster_config)
    gt_classes = list(config.gt_classes)
    meta = {
        # schema and code version, grid, raster config, channels, keys and conventions of the samples
        **raster_metadata(grid, config, has_ground_truth),
        "format": fmt,
        "channels": {"input_2d": list(INPUT_2D_CHANNELS), "input_3d_features": list(INPUT_3D_FEATURES)},
        "gt_classes": gt_classes,
        "encoding": encoding_metadata(),
        "counts": counts or {},
        # units and meaning of every key, the GT, manifest columns; an input-only dataset lists no gt_* key
        **describe_dataset(grid, tuple(gt_classes) if has_ground_truth else ()),
    }
    meta.update(extra)
    return meta


def _raster_config(config: RasterConfig | Mapping | None) -> RasterConfig:
    """A RasterConfig from itself, its metadata dict (defaults for missing keys) or None (the defaults)."""
    if isinstance(config, RasterConfig):
        return config
    d = dict(config or {})
    if "gt_classes" in d:
        d["gt_classes"] = tuple(d["gt_classes"])
    return RasterConfig(**d)


def write_dataset_metadata(out_dir: Path, meta: dict) -> Path:
    """Write `out_dir/metadata.json` atomically; schema_version, code_version and encoding are filled in if absent."""
    from .shard import FORMATS

    if meta.get("format") not in FORMATS:
        raise ValueError(f"metadata format {meta.get('format')!r} must be one of {FORMATS}")
    doc = {"schema_version": SCHEMA_VERSION, "code_version": __version__, "encoding": encoding_metadata(), **meta}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if doc["format"] == "zarr":  # the directory and shards/ as zarr groups: zarr.open_group(out_dir) lists the shards
        from .zarr_shard import write_group_json

        write_group_json(out_dir, {"occflow_dataset": {"schema_version": doc["schema_version"], "doc": METADATA_NAME}})
        write_group_json(out_dir / SHARDS_DIR)
    path = out_dir / METADATA_NAME
    return write_text_atomic(path, json.dumps(doc, indent=1, sort_keys=True, allow_nan=False))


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
    try:
        if isinstance(path, str):
            try:
                text = urls.read_whole(path).decode("utf-8")
            except urls.ObjectNotFoundError:
                raise FileNotFoundError(path) from None
        else:
            text = path.read_text()
        meta = json.loads(text)
    except FileNotFoundError:
        raise ShardError("dataset has no metadata.json", path) from None
    except (OSError, ValueError) as e:
        raise ShardError(f"unreadable metadata: {e}", path) from e
    if not isinstance(meta, dict):
        raise ShardError("metadata.json is not a JSON object", path)
    return meta


def check_schema_version(meta: dict, path: Path) -> None:
    """SchemaMismatchError unless the dataset was written with this code's schema version."""
    got = meta.get("schema_version")
    if got != SCHEMA_VERSION:
        raise SchemaMismatchError(
            f"dataset has schema version {got!r}, this code reads version {SCHEMA_VERSION}; re-rasterize it", path
        )


def grid_from_metadata(meta: dict) -> GridPreset:
    """The dataset's grid preset (its numbers as recorded, checked against the named preset if known)."""
    from ..schema.grids import grid_from_metadata as from_meta

    return from_meta(meta)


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


def has_ground_truth_from_metadata(meta: dict) -> bool:
    """Whether the dataset's samples carry ground truth (False: test split, inputs only; absent = True)."""
    value = meta.get("has_ground_truth", True)
    if not isinstance(value, bool):
        raise ValueError(f"metadata has_ground_truth must be true or false, got {value!r}")
    return value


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


def gt_classes_from_metadata(meta: dict) -> tuple[str, ...]:
    """Agent classes with ground truth in this dataset; () for a dataset without ground truth."""
    if not has_ground_truth_from_metadata(meta):
        return ()
    classes = meta.get("gt_classes") or (meta.get("raster_config") or {}).get("gt_classes") or ["vehicles"]
    bad = [c for c in classes if c not in GT_CLASSES]
    if bad:
        raise ValueError(f"metadata gt_classes {bad} unknown; known {GT_CLASSES}")
    return tuple(classes)
