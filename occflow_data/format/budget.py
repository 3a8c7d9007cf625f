"""What a decoder may build from one blob: the array the schema says it is, and the bytes it may inflate to get
there (docs/ENCODING.md, "Reading safely").

The expected shape of a stored array comes from the most precise source a reader has: the dataset's metadata
(Dataset, validate, inspect of a dataset: the exact SPEC §5 shapes at its grid, ground-truth classes and
waypoints), a zarr array's own metadata (its chunk shape), or, where a reader has neither (a webdataset stream
through occflow_decoder, a lone tar shard), the schema's envelope: every shape a dataset of this schema can hold
under that key. An expectation is a tuple with, per axis, an int (that size) or a range (the sizes allowed).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

from ..errors import ShardError
from ..schema import channels as ch
from ..schema.grids import GRID_PRESETS, OUTPUT_SIZE, grid_from_metadata
from ..schema.info import gt_classes_from_metadata
from ..schema.sample import GT_CLASSES, GT_FIELDS, gt_key, sample_keys

MAX_ELEMENTS = 1 << 28  # no stored array may declare more elements, whatever else is known
MAX_OTHER_BYTES = 64 << 20  # an array key outside the schema, read without metadata that sizes it
PART_FACTOR = 2  # the parts of a blob inflate, in all, to at most this many times its array's bytes ...
PART_SLACK = 1 << 16  # ... plus this (headers of tiny arrays)
# The envelope's bound on the ground truth's waypoints, for readers without metadata: a dataset's own count (its
# metadata.json, its zarr arrays) is always the exact one. Twice WOMD's 8 seconds of future at one per second.
MAX_WAYPOINTS = 16
MAX_INPUT_SIZE = max(g.input_size for g in GRID_PRESETS.values())  # H = W of the largest grid preset
RASTER_KEYS_DTYPE = "<f4"  # input_2d and every gt_* array
INPUT_3D_KEYS = ("input_3d_coords", "input_3d_feats")
INPUT_3D = "input_3d"  # the stored key of the 3D input (both SPEC keys)
METADATA_NAME = "metadata.json"  # a dataset's metadata document (what sizes its arrays exactly)


def part_budget(array_bytes: int) -> int:
    """Bytes all parts of a blob of an array of `array_bytes` may inflate to, together."""
    return PART_FACTOR * array_bytes + PART_SLACK


def _envelope() -> dict[str, tuple]:
    side = range(1, MAX_INPUT_SIZE + 1)
    waypoints = range(1, MAX_WAYPOINTS + 1)
    out: dict[str, tuple] = {
        "input_2d": (len(ch.INPUT_2D_CHANNELS), side, side),
        "input_3d": (range(1, ch.INPUT_3D_TIME_STEPS + 1), side, side),
    }
    for c in GT_CLASSES:
        for f in GT_FIELDS:
            out[gt_key(c, f)] = (waypoints, OUTPUT_SIZE, OUTPUT_SIZE) + ((2,) if f == "flow" else ())
    return out


ENVELOPE = _envelope()


def is_schema_raster(key: str) -> bool:
    """input_2d or a ground-truth key of the schema: a float32 `raster` blob and nothing else."""
    return key == "input_2d" or (key.startswith("gt_") and key in ENVELOPE)


def expected_shape(key: str, known: Mapping[str, tuple] | None = None) -> tuple | None:
    """The expectation for the array stored under `key`: the dataset's (`known`, from schema_shapes) when it has
    one, else the schema's envelope; None for keys outside the schema (then MAX_OTHER_BYTES bounds it)."""
    if known is not None and key in known:
        return known[key]
    return ENVELOPE.get(key)


def schema_shapes(meta: Mapping) -> dict[str, tuple]:
    """The exact shape of every stored array of a dataset with metadata `meta` (its grid and ground truth), the 3D
    input as its voxel grid [T, H, W]; {} when the metadata names no grid (readers then use the envelope).

    Raises:
        ValueError: a grid or ground-truth entry that is not one (hostile metadata is refused, not ignored).
    """
    if meta.get("grid") is None:
        return {}
    try:
        spec = sample_keys(grid_from_metadata(meta), gt_classes_from_metadata(meta))
    except (KeyError, TypeError) as e:
        raise ValueError(f"metadata grid or gt_classes unreadable: {type(e).__name__}: {e}") from None
    out = {k: s.shape for k, s in spec.items() if None not in s.shape and s.dtype != "str"}
    size = spec["input_2d"].shape[-1]
    out[INPUT_3D] = (ch.INPUT_3D_TIME_STEPS, size, size)
    return out


def read_dataset_metadata(directory: Path | str) -> dict:
    """The metadata document of a dataset directory; ShardError if missing or not JSON."""
    path = Path(directory) / METADATA_NAME
    return load_metadata(path.read_text, path)


def load_metadata(read: Callable[[], str | bytes], path: Path | str,
                  missing: tuple[type[BaseException], ...] = (FileNotFoundError,)) -> dict:
    """metadata.json's document from `read()` (a file's or an object's bytes at `path`); ShardError naming `path`
    when `read` raises one of `missing`, the bytes are unreadable or not a JSON object."""
    try:
        meta = json.loads(read())
    except missing:
        raise ShardError("dataset has no metadata.json", path) from None
    except (OSError, ValueError) as e:
        raise ShardError(f"unreadable metadata: {e}", path) from e
    if not isinstance(meta, dict):
        raise ShardError("metadata.json is not a JSON object", path)
    return meta


def metadata_shapes(metadata: Mapping | str | Path | None) -> dict[str, tuple]:
    """schema_shapes of a dataset's metadata given as a dict, its metadata.json or its directory ({} for None)."""
    if metadata is None:
        return {}
    if not isinstance(metadata, Mapping):
        path = Path(metadata)
        metadata = read_dataset_metadata(path.parent if path.name == METADATA_NAME else path)
    return schema_shapes(metadata)
