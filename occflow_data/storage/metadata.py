"""metadata.json: what a dataset directory holds (schema version, grid numbers, channels, encoding, counts)."""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

from .._version import __version__
from ..errors import SchemaMismatchError, ShardError
from ..schema import GT_CLASSES, SCHEMA_VERSION, GridPreset, describe_dataset, get_grid
from ..schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
from .encoding import encoding_metadata

METADATA_NAME = "metadata.json"


def dataset_metadata(fmt: str, grid: GridPreset, raster_config: dict | None = None, counts: dict | None = None,
                     **extra) -> dict:
    """The full metadata document of a dataset of `fmt` shards at `grid` (extra keys, e.g. raster_metadata, merged)."""
    gt_classes = list((raster_config or {}).get("gt_classes", ["vehicles"]))
    meta = {
        "schema_version": SCHEMA_VERSION,
        "code_version": __version__,
        "format": fmt,
        "grid": grid.to_metadata(),
        "channels": {"input_2d": list(INPUT_2D_CHANNELS), "input_3d_features": list(INPUT_3D_FEATURES)},
        "raster_config": raster_config or {},
        "gt_classes": gt_classes,
        "encoding": encoding_metadata(),
        "counts": counts or {},
        **describe_dataset(grid, tuple(gt_classes)),  # units and meaning of every key, the GT, manifest columns
    }
    meta.update(extra)
    return meta


def write_dataset_metadata(out_dir: Path, meta: dict) -> Path:
    """Write `out_dir/metadata.json` atomically; schema_version, code_version and encoding are filled in if absent."""
    from .shard import FORMATS

    if meta.get("format") not in FORMATS:
        raise ValueError(f"metadata format {meta.get('format')!r} must be one of {FORMATS}")
    doc = {"schema_version": SCHEMA_VERSION, "code_version": __version__, "encoding": encoding_metadata(), **meta}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / METADATA_NAME
    tmp = out_dir / f".{METADATA_NAME}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_dataset_metadata(directory: Path) -> dict:
    """The metadata document of a dataset directory; ShardError if missing or not JSON."""
    path = Path(directory) / METADATA_NAME
    try:
        meta = json.loads(path.read_text())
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
    g = meta.get("grid")
    if isinstance(g, str):
        return get_grid(g)
    if not isinstance(g, dict) or not {"name", "supersample", "margin"} <= set(g):
        raise ValueError(f"metadata grid {g!r} lacks name/supersample/margin")
    return GridPreset(name=g["name"], supersample=int(g["supersample"]), margin=int(g["margin"]))


def gt_classes_from_metadata(meta: dict) -> tuple[str, ...]:
    """Agent classes with ground truth in this dataset."""
    classes = meta.get("gt_classes") or (meta.get("raster_config") or {}).get("gt_classes") or ["vehicles"]
    bad = [c for c in classes if c not in GT_CLASSES]
    if bad:
        raise ValueError(f"metadata gt_classes {bad} unknown; known {GT_CLASSES}")
    return tuple(classes)
