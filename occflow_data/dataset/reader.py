"""open_dataset: a rasterized dataset directory of either shard format as a sequence of samples.

Reading a sample is two stages, as in webdataset's pipelines: `Dataset.read(i)` gives its member bytes (the columns'
members, CRC-checked, grouped as webdataset groups a tar sample: member name -> bytes, "__url__" the shard, "__key__"
the sample's index there), `Dataset.decode(raw)` decodes them as the dataset's ReadPlan says
(format.members.decode_members, the decode stage of every reader). `dataset[i]` is the two in a row; the torch
stream runs them into the rows of a batch (torch_adapters.stream.read_batch).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path, PurePosixPath

import numpy as np
import pyarrow as pa

from ..errors import ShardError
from ..schema import channels as ch
from ..format.arrays import clear_written, members_for
from ..format.blob import ShardBlobError
from ..format.budget import schema_shapes
from ..format.members import decode_members
from ..format.packed_arrays import is_raster_key
from ..format.read_plan import ReadPlan
from ..memory import OutputPool
from ..storage.crc32c import crc32c
from ..storage.file_reads import as_shard_error, read_window
from ..storage.formats import FORMATS
from .manifest import read_manifest
from .metadata import check_schema_version, read_dataset_metadata
from .names import MANIFEST_NAME, METADATA_NAME

ChannelSpec = str | int | slice | Iterable


def resolve_channels(spec: ChannelSpec | None) -> list[int] | None:
    """input_2d channel indices of a selection: channel names ('speed_t10'), group names of
    schema.channels.CHANNEL_GROUPS ('vehicle_occupancy', 'road_types', ...), 'occupancy' (channels 0-21), ints,
    slices, or a list of any of these; in the given order, each channel once. None selects all."""
    if spec is None:
        return None
    names = {n: i for i, n in enumerate(ch.INPUT_2D_CHANNELS)}
    groups = {**{k: list(range(98))[v] for k, v in ch.CHANNEL_GROUPS.items()}, "occupancy": list(range(22)),
              "road": list(range(ch.ROAD.start, ch.ROAD.stop))}
    out: list[int] = []

    def add(item) -> None:
        if isinstance(item, str):
            if item in names:
                out.append(names[item])
            elif item in groups:
                out.extend(groups[item])
            else:
                raise ValueError(f"unknown input_2d channel or group {item!r}; groups: {sorted(groups)}")
        elif isinstance(item, (int, np.integer)) and not isinstance(item, bool):
            if not 0 <= int(item) < len(names):
                raise ValueError(f"input_2d channel {item} outside [0, {len(names)})")
            out.append(int(item))
        elif isinstance(item, slice):
            out.extend(range(len(names))[item])
        elif isinstance(item, Iterable):
            for x in item:
                add(x)
        else:
            raise ValueError(f"cannot select input_2d channels with {item!r}")

    add(spec)
    seen: set[int] = set()
    return [c for c in out if not (c in seen or seen.add(c))]


def confined(root: Path, rel: str) -> Path:
    """root / rel, refusing absolute paths, '..', and paths that leave `root` through a symlink (ShardError)."""
    p = PurePosixPath(rel)
    if not rel or p.is_absolute() or "\\" in rel or any(part in ("..", "") for part in p.parts) or "\x00" in rel:
        raise ShardError(f"manifest path {rel!r} leaves the dataset directory or is not a relative path", root)
    path = Path(root) / p
    real_root = os.path.realpath(root)
    real = os.path.realpath(path)
    if not (real == real_root or real.startswith(real_root + os.sep)):
        raise ShardError(f"manifest path {rel!r} leads outside the dataset directory (a symlink?)", root)
    return path


def _list_column(table: pa.Table, name: str, width: int, numeric: bool = True) -> np.ndarray:
    """A list column as a [rows, width] array (ShardError unless every list has `width` items)."""
    if name not in table.column_names:
        raise ShardError(f"manifest lacks column {name}")
    col = table[name].combine_chunks()
    flat = col.flatten().to_numpy(zero_copy_only=False)
    if len(flat) != width * len(table):
        raise ShardError(f"manifest column {name} does not hold {width} values on every row")
    return (flat.astype(np.int64) if numeric else flat.astype(object)).reshape(len(table), width)


class Dataset(Sequence):
    """Samples of a dataset directory in (shard, index_in_shard) order; dict of SPEC §5 keys (or `columns`) each.

    Random access goes through the manifest: each member is one read at a recorded offset of a recorded file (a
    tar shard, or a zarr array's shard file), checked against its CRC-32C. Files are opened on first use, so the
    object pickles into DataLoader workers without open handles. Every file the manifest names must lie inside
    the directory.

    Attributes:
        root, metadata, manifest (sorted by (shard, index_in_shard)), shards (paths relative to root), format,
        member_names, columns, channels (input_2d channel indices read, None = all), channel_names.
    """

    def __init__(self, root: Path, columns: Iterable[str] | None = None, channels: ChannelSpec | None = None,
                 zero_others: bool = False, reuse_outputs: bool = False):
        manifest = self._open(root)
        check_schema_version(self.metadata, self.root / METADATA_NAME)
        self.format = self.metadata.get("format")
        if self.format not in FORMATS:
            raise ShardError(f"metadata format {self.format!r} is not one of {FORMATS}", self.root / METADATA_NAME)
        with as_shard_error(self.root / MANIFEST_NAME, "unreadable manifest"):
            self._index_manifest(manifest())
        self.columns = None if columns is None else list(columns)
        wanted = members_for(self.member_names, self.columns)
        self._members = [self.member_names.index(m) for m in wanted]
        self.channels = resolve_channels(channels)
        self.zero_others = bool(zero_others) and self.channels is not None
        self.channel_names = [ch.INPUT_2D_CHANNELS[c] for c in (self.channels or range(len(ch.INPUT_2D_CHANNELS)))]
        self._expect = self._expected_shapes()
        self.plan = ReadPlan(self.columns, self.channels, self.zero_others, expect=self._expect)
        self._handles: dict[int, object] = {}
        self.reuse_outputs = bool(reuse_outputs)
        self._pool = OutputPool()
        self._pooled = self._pooled_shapes() if self.reuse_outputs else {}

    def _open(self, root) -> Callable[[], pa.Table]:
        """Set root and metadata; the manifest's reader (the points where a dataset in an object store differs:
        dataset/bucket_reader.py)."""
        self.root = Path(root)
        if not self.root.is_dir():
            raise ShardError("not a dataset directory" if self.root.exists() else "no such dataset directory",
                             self.root)
        self.metadata = read_dataset_metadata(self.root)
        return lambda: read_manifest(self.root)

    def _confine(self, rel: str) -> None:
        confined(self.root, rel)

    def _index_manifest(self, table: pa.Table) -> None:
        self.manifest = table.sort_by([("shard", "ascending"), ("index_in_shard", "ascending")])
        shard_col = self.manifest["shard"].to_numpy(zero_copy_only=False)
        uniq, inverse = np.unique(shard_col.astype(str), return_inverse=True)
        self.shards = [str(s) for s in uniq]
        for s in self.shards:
            self._confine(s)
        self._shard_of = inverse.astype(np.int64).reshape(-1)
        self._index_in_shard = self.manifest["index_in_shard"].to_numpy()
        names = self.manifest["member_names"][0].as_py() if len(self.manifest) else []
        self.member_names = names
        width = len(names)
        self._offsets = _list_column(self.manifest, "member_offsets", width)
        self._sizes = _list_column(self.manifest, "member_sizes", width)
        self._crcs = _list_column(self.manifest, "member_checksums", width)
        files = _list_column(self.manifest, "member_files", width, numeric=False)
        uniq_files, file_of = np.unique(files.astype(str), return_inverse=True)
        self._files = [str(f) for f in uniq_files]
        for f in self._files:
            self._confine(f)
        self._file_of = file_of.reshape(files.shape)

    def _expected_shapes(self) -> dict[str, tuple]:
        """What each stored array must be (checked before decoding: hostile shards); keys the metadata does not
        size get the schema's envelope (format.budget)."""
        try:
            return schema_shapes(self.metadata)
        except ValueError as e:
            raise ShardError(str(e), self.root / METADATA_NAME) from None

    def _pooled_shapes(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """Dense raster outputs (input_2d, float32 gt_*) this dataset decodes into reused arrays."""
        keys = {m.partition(".")[0] for m in (self.member_names[j] for j in self._members) if m.endswith(".ofb")}
        out = {}
        for key, shape in self._expect.items():
            if key not in keys or not is_raster_key(key):
                continue
            if key == "input_2d" and self.channels is not None and not self.zero_others:
                shape = (len(self.channels), *shape[1:])
            out[key] = (tuple(shape), np.dtype(np.float32))
        return out

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_handles"] = {}
        return state  # (the pool pickles empty)

    def __len__(self) -> int:
        return len(self.manifest)

    def _read(self, file: int, offset: int, size: int) -> bytes:
        f = self._handles.get(file)
        if f is None:
            path = confined(self.root, self._files[file])
            try:
                f = self._handles[file] = os.open(path, os.O_RDONLY)
            except FileNotFoundError:
                raise ShardError("shard file missing", path) from None
            except OSError as e:
                raise ShardError(f"cannot open the shard file: {e.strerror or e}", path) from None
        return read_window(f, self.root / self._files[file], offset, size)

    def _where(self, i: int) -> str:
        return f"{self.root / self.shards[self._shard_of[i]]}: sample {self._index_in_shard[i]}"

    def members(self, i: int) -> dict[str, bytes]:
        """The raw member bytes of sample i (0 <= i < len) that the columns need, CRC-checked."""
        out = {}
        for m in self._members:
            data = self._read(int(self._file_of[i, m]), int(self._offsets[i, m]), int(self._sizes[i, m]))
            if crc32c(data) != int(self._crcs[i, m]):
                raise ShardBlobError(f"{self._where(i)}: member {self.member_names[m]!r} fails its CRC-32C")
            out[self.member_names[m]] = data
        return out

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self.get(i)

    def read(self, i: int) -> dict:
        """The read stage: sample i's member bytes that the columns need, CRC-checked, as webdataset groups a sample
        (member name -> bytes; "__url__" its shard and "__key__" its index there, which name it in errors)."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"sample index {i} out of range for a dataset of {n}")
        i = i % n
        return {"__url__": self.root / self.shards[self._shard_of[i]], "__key__": int(self._index_in_shard[i]),
                **self.members(i)}

    def get(self, i: int, out: Mapping[str, np.ndarray] | None = None, packed: bool = False,
            written: Mapping[str, list] | None = None) -> dict:
        """Sample i, as self[i]: read(i), then decode it (see decode for `out`, `packed` and `written`)."""
        _check_packed(packed)
        return self.decode(self.read(i), out=out, packed=packed, written=written)

    def decode(self, raw: Mapping[str, bytes], out: Mapping[str, np.ndarray] | None = None, packed: bool = False,
               written: Mapping[str, list] | None = None) -> dict:
        """The decode stage: a sample as read() gives it, decoded as the dataset's plan says; `out` maps raster keys
        (input_2d, gt_*) to all-zero arrays to decode into.

        Decoding into rows of one zeroed [B, ...] buffer per key gives a batch without the copy of a stack.
        With `packed` the raster keys come as `PackedRaster`s (their stored entries) and the 3D input as
        `PackedVoxels`: a small hand-off, made dense where it is used. input_2d holds the selected `channels`
        only, or all 98 with the others +0.0 when `zero_others`. Dense rasters not given in `out` are fresh
        arrays; with `reuse_outputs` they are decoded into arrays of an earlier call that nothing refers to any
        more, handed out read-only so that no edit can leak into a later sample (memory.OutputPool: the values are
        those of fresh zeros plus the sample's). `written` maps keys of `out` to lists that collect where the
        decode stored values, so that a caller who reuses its buffers can zero just those
        (format.arrays.clear_written).
        """
        _check_packed(packed)
        plan = self.plan.with_packed(packed)
        given = {} if out is None else dict(out)
        record = {} if written is None else dict(written)
        pooled = []
        for key, (shape, dtype) in self._pooled.items():
            if key not in given and not packed:
                got = self._pool.take(key, shape, dtype, clear_written)
                if got is not None:
                    given[key], record[key] = got
                    pooled.append(key)
        try:
            sample = decode_members(raw, plan, out=given, written=record)
        except BaseException:
            for key in pooled:
                self._pool.discard(key, given[key])
            raise
        for key in pooled:
            given[key].flags.writeable = False  # the pool clears only what its decode wrote: edits must not happen
        return sample

    def __iter__(self) -> Iterator[dict]:
        for i in range(len(self)):
            yield self.get(i)

    def close(self) -> None:
        """Close open shard files (they reopen on next use) and release the reused output arrays."""
        for f in self._handles.values():
            os.close(f)
        self._handles = {}
        self._pool.clear()


def _check_packed(packed: object) -> None:
    if not isinstance(packed, bool):  # a key list (the old form) would read as True and pack every raster
        raise TypeError(f"packed is True or False, got {packed!r}")


URL_DATASET: type[Dataset] = Dataset  # the Dataset of a prefix URL: dataset/bucket_reader.py sets it on import


def open_dataset(root: Path | str, columns: Iterable[str] | None = None, channels: ChannelSpec | None = None,
                 zero_others: bool = False, reuse_outputs: bool = False) -> Dataset:
    """Open a dataset directory, or a dataset prefix URL in an object store (format from metadata.json).

    Args:
        columns: sample keys to decode (default all).
        channels: input_2d channels to read (names, group names, indices; see resolve_channels): only their
            channel groups are read and decoded, and input_2d is [len(channels), H, W] in that order.
        zero_others: keep all 98 channels instead, the unselected ones +0.0 (a model with a fixed input layout).
        reuse_outputs: decode the dense rasters (input_2d, gt_*) into arrays of earlier samples that nothing refers
            to any more, instead of fresh ones (saves the kernel's zeroing of fresh pages: about half the dense
            decode time at the paper preset). Those arrays come read-only; copy one to edit it.

    Raises:
        ShardError: missing/unreadable metadata or manifest (any failure of the file layers beneath, named), or a
            manifest path outside the directory.
        SchemaMismatchError: written with another schema version.
        ValueError: a column the dataset does not have, or an unknown channel.
    """
    from ..urls import is_url

    if is_url(str(root)):  # a dataset prefix in an object store: s3://bucket/prefix, gs://..., any fsspec URL
        return URL_DATASET(str(root), columns=columns, channels=channels, zero_others=zero_others,
                           reuse_outputs=reuse_outputs)
    return Dataset(root, columns=columns, channels=channels, zero_others=zero_others, reuse_outputs=reuse_outputs)
