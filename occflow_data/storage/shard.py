"""Writing one shard of either format atomically, and reading shards back without a manifest."""

from __future__ import annotations

import contextlib
import itertools
import json
import uuid
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from ..atomic import remove_path, replace_durably, temp_path, with_path
from ..format.arrays import encoding_metadata
from ..format.budget import schema_shapes
from ..format.members import decode_members, encode_sample
from ..format.read_plan import ReadPlan
from .crc32c import crc32c_concat, shard_files
from .formats import FORMAT_SUFFIXES, FORMATS, SHARD_SUFFIXES
from .tar_shard import TarShardWriter, iter_tar_members
from .zarr_shard import ATTRS_KEY as ZARR_ATTRS_KEY
from .zarr_shard import ZarrShardWriter, iter_zarr_members, member_files, per_sample_arrays

WRITERS = {"zarr": ZarrShardWriter, "webdataset": TarShardWriter}
MANIFEST_SOURCE_DEFAULTS = {"source_file": "", "source_record": -1, "source_offset": -1}


# What every shard repeats of its dataset's metadata: enough to know a shard's samples on their own (versions,
# grid, raster settings, classes, frame). Channel names and units ride on the arrays; key meanings, GT and manifest
# descriptions stay in metadata.json only, so a small shard does not pay ~10 KB of documentation.
SHARD_METADATA_KEYS = ("schema_version", "code_version", "format", "grid", "raster_config", "gt_classes",
                       "has_ground_truth", "conventions")


def shard_metadata(meta: dict) -> dict:
    """The part of a dataset's metadata that each shard records (SHARD_METADATA_KEYS present in `meta`)."""
    return {k: meta[k] for k in SHARD_METADATA_KEYS if k in meta}


def shard_suffix(fmt: str) -> str:
    """'.zarr' for zarr, '.tar' for webdataset."""
    try:
        return FORMAT_SUFFIXES[fmt]
    except KeyError:
        raise ValueError(f"unknown shard format {fmt!r}; choose one of {FORMATS}") from None


def shard_format(path: Path) -> str:
    """The format of a shard path, from its suffix."""
    for fmt, suffix in FORMAT_SUFFIXES.items():
        if Path(path).name.endswith(suffix):
            return fmt
    raise ValueError(f"{path}: not a shard (expected a name ending in one of {sorted(SHARD_SUFFIXES)})")


def _replace(tmp: Path, path: Path) -> None:
    """Move a finished (fsynced) shard into place; an older shard directory of the same name is moved aside first,
    then removed."""
    if path.exists() and path.is_dir():
        old = path.with_name(f".{path.name}.old-{uuid.uuid4().hex[:8]}")
        replace_durably(path, old)
        replace_durably(tmp, path)
        remove_path(old)
    else:
        replace_durably(tmp, path)


def write_shards(fmt: str, shards_dir: Path, items: Iterable[tuple[object, dict]], dataset_meta: dict,
                 per_shard: int, name_of: Callable[[int], str]) -> Iterator[tuple[str, list[dict]]]:
    """Write `items` as consecutive shards of `per_shard` samples, shard k named `name_of(k)` in `shards_dir`,
    streaming (one shard's samples at a time); yields (name, manifest rows) as each shard is complete.

    An OSError names the shard it was writing.
    """
    if per_shard < 1:
        raise ValueError(f"per_shard must be >= 1, got {per_shard}")
    stream = iter(items)
    for k in itertools.count():
        first = next(stream, None)
        if first is None:
            return
        name = name_of(k)
        chunk = itertools.chain([first], itertools.islice(stream, per_shard - 1))
        try:
            rows = write_shard(fmt, Path(shards_dir) / name, chunk, dataset_meta)
        except OSError as e:  # the items' own reads name their files, so this is the write
            raise with_path(e, Path(shards_dir) / name) from e
        yield name, rows


def _grid_size(dataset_meta: dict) -> int | None:
    grid = dataset_meta.get("grid")
    return grid.get("input_size") if isinstance(grid, dict) else None


def write_shard(
    fmt: str, path: Path, items: Iterable[tuple[object, dict]], dataset_meta: dict, shard_name: str | None = None
) -> list[dict]:
    """Encode samples into one shard at `path`, written under a temporary name and renamed when complete.

    Args:
        fmt: "zarr" or "webdataset"; `path` must end in shard_suffix(fmt).
        items: (sample, extra) pairs; a sample is a SPEC §5 dict or a raster.compact.CompactSample (encoded
            from its compact layers, never made dense); extra holds what the caller knows (source_file,
            source_record, source_offset, any other manifest columns; for a SPEC dict the num_agents its
            rasterizer drew, else the manifest says -1).
        dataset_meta: the dataset's metadata (its shard_metadata part is recorded in the shard's attributes; its grid
            fixes the 3D grid).
        shard_name: the manifest's `shard` value; default "<parent dir name>/<file name>" (e.g. "shards/t-0.zarr").

    Returns:
        One manifest row per sample (see manifest.MANIFEST_COLUMNS).
    """
    path = Path(path)
    if not path.name.endswith(shard_suffix(fmt)):
        raise ValueError(f"{path}: a {fmt} shard must be named *{shard_suffix(fmt)}")
    shard_name = shard_name or f"{path.parent.name}/{path.name}"
    tmp = temp_path(path)
    attrs = {"format": fmt, "encoding": encoding_metadata(), "dataset": shard_metadata(dataset_meta)}
    size = _grid_size(dataset_meta)
    rows: list[dict] = []
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = None
    try:
        writer = WRITERS[fmt](tmp, attrs)
        for index, (sample, extra) in enumerate(items):
            encoded = encode_sample(sample, size)
            sid = encoded.values.get("scenario_id", "")
            added = writer.add(encoded.values)
            members = added.members
            row = {"scenario_id": sid, **MANIFEST_SOURCE_DEFAULTS, **encoded.counts, **extra}
            row.update(
                shard=shard_name,
                index_in_shard=index,
                byte_size=sum(len(b) for b in members.values()),
                checksum=crc32c_concat(members.values()),
                has_ground_truth=encoded.has_ground_truth,
                member_names=list(members),
                member_files=[f"{shard_name}/{f}" if f else shard_name for f in added.files],
                member_offsets=added.offsets,
                member_sizes=[len(b) for b in members.values()],
                member_checksums=[crc32c_concat([b]) for b in members.values()],
            )
            rows.append(row)
        writer.close()
        writer = None
        _replace(tmp, path)
    except BaseException:
        if writer is not None:
            with contextlib.suppress(OSError):  # closing flushes, and a full disk fails that flush too
                writer.abort()
        remove_path(tmp, ignore_errors=True)  # (a failed cleanup must not hide why the write failed)
        raise
    files = json.dumps(shard_files(path))
    for row in rows:
        row["shard_files"] = files
    return rows


def layout_member_files(path: Path, names: list[str], recorded: list[str], index: int) -> list[str]:
    """The file of each member of sample `index` as the format lays shard `path` out, relative to the shard ("" =
    the shard file itself): a tar holds every member itself, a zarr group one file per array or, for the arrays it
    holds one chunk file per sample, per sample (zarr_shard.member_files; `recorded`: the files a manifest row
    names)."""
    if shard_format(path) != "zarr":
        return [""] * len(names)
    return member_files(names, recorded, index, per_sample_arrays(path, names))


def iter_shard_members(path: Path) -> Iterator[tuple[int, dict[str, memoryview], dict[str, int]]]:
    """(index in shard, member name -> bytes, member name -> offset in its file) of every sample of a shard."""
    path = Path(path)
    if shard_format(path) == "zarr":
        return iter_zarr_members(path)
    return iter_tar_members(path)


def shard_expectations(path: Path) -> dict[str, tuple]:
    """The stored shapes a lone shard's own metadata gives (a zarr group's attributes name its dataset's grid and
    ground truth); {} for a tar, whose samples then get the schema's envelope (format.budget)."""
    if shard_format(path) != "zarr":
        return {}
    try:
        doc = json.loads((Path(path) / "zarr.json").read_bytes()[: 1 << 20])
        meta = doc["attributes"][ZARR_ATTRS_KEY]["dataset"]
        return schema_shapes(meta) if isinstance(meta, dict) else {}
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return {}  # (the envelope then bounds every array)


def iter_shard(path: Path, columns: Iterable[str] | None = None) -> Iterator[dict]:
    """Decoded samples of one shard (only `columns` when given), in order, without a manifest."""
    plan = ReadPlan(columns=None if columns is None else tuple(columns), expect=shard_expectations(path))
    for index, members, _ in iter_shard_members(path):
        yield decode_members(members, plan, where=f"{path}: sample {index}")
