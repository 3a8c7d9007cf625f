"""zarr v3 shard groups: one real array per sample key, first axis = sample (docs/ENCODING.md, "zarr").

Layout of ``<task>-<k>.zarr`` (a directory, a zarr v3 group):
- ``zarr.json``: the group; attribute ``occflow_shard`` = {format, encoding, count, members, dataset (shard_metadata)}.
- one array per key (``scenario_id``, ``sdc_pose``, ``input_2d``, ``input_3d``, ``gt_*``): shape [n, ...], one zarr
  shard file of all n samples (``<key>/c/0/.../0``) holding one inner chunk per sample in the sharding codec's
  layout (the chunks, then an index of (offset, nbytes) per chunk and its CRC-32C) — except the arrays of
  PER_SAMPLE_KEYS (input_2d), which are one plain zarr chunk file per sample (``input_2d/c/<i>/0/0/0``, no
  sharding): zarr copies a decoded chunk into its output once instead of twice, which for the 231 MB paper-grid
  sample is most of a plain zarr read (docs/BENCHMARKS.md). Chunks are the sample's `.ofb` blob (codec
  ``occflow``, registered with zarr through an entry point), a vlen-utf8 string or little-endian float64
  (``bytes``). Arrays carry dimension_names and their SPEC §5 attributes. Groups written before PER_SAMPLE_KEYS
  hold input_2d sharded like the rest; every reader takes both (an array's zarr.json says which).
- ``channel``: the 98 input_2d channel names, the coordinate of the ``channel`` dimension (xarray).

The writer writes the chunk bytes itself (the encoder already made them) and the metadata as JSON, so writing
costs no zarr machinery; plain zarr reads everything back (tests hold both to the bit).
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..atomic import write_bytes_atomic, write_text_atomic
from ..errors import ShardError
from ..schema import channels as ch
from ..format.blob import read_header
from ..format.members import ZARR_POSE_EXT, ZARR_STRING_EXT, zarr_members
from ..format.zarr_codec import CODEC_NAME
from .crc32c import crc32c
from .container import ShardWriter
from .file_reads import read_window

ATTRS_KEY = "occflow_shard"
MAX_UINT64 = (1 << 64) - 1
_GT_DIMS = {
    3: ("sample", "waypoint", "out_row", "out_col"),
    4: ("sample", "waypoint", "out_row", "out_col", "flow_axis"),
}


PER_SAMPLE_KEYS = ("input_2d",)  # arrays written as one chunk file per sample, not one zarr shard


def chunk_file(key: str, ndim: int, sample: int | None = None) -> str:
    """The file of array `key` of `ndim` dimensions relative to the group: its zarr shard file (all of its
    samples), or with `sample` that sample's own chunk file (PER_SAMPLE_KEYS)."""
    return "/".join([key, "c", *["0"] * ndim] if sample is None else [key, "c", str(sample), *["0"] * (ndim - 1)])


def is_sharded(array_json: dict) -> bool:
    """Whether an array's zarr.json holds its samples in one zarr shard file (else one chunk file per sample)."""
    codecs = array_json.get("codecs") or [{}]
    return isinstance(codecs[0], dict) and codecs[0].get("name") == "sharding_indexed"


def member_files(names: list[str], recorded: list[str], index: int, per_sample: frozenset[str]) -> list[str]:
    """The file of each member of sample `index` as this layout writes it, relative to the group (`per_sample`: the
    arrays of this group held one chunk file per sample); an array's number of axes is taken from its file in
    `recorded` (the member files a manifest row names, "<shard>/<key>/c/0/...")."""
    out = []
    for name, f in zip(names, recorded):
        key = name.partition(".")[0]
        ndim = f.rsplit("/c/", 1)[-1].count("/") + 1 if "/c/" in f else 0
        out.append(chunk_file(key, ndim, index if key in per_sample else None))
    return out


def per_sample_arrays(path: Path, names: list[str]) -> frozenset[str]:
    """The arrays of shard group `path` held one chunk file per sample (their zarr.json has no sharding codec)."""
    keys = {str(n).partition(".")[0] for n in names}
    out = set()
    for key in keys:
        try:
            doc = json.loads((Path(path) / key / "zarr.json").read_text())
        except (OSError, ValueError):
            continue  # an unreadable array is the reader's fault to report, not the layout's
        if isinstance(doc, dict) and not is_sharded(doc):
            out.add(key)
    return frozenset(out)


def _dims(key: str, ndim: int) -> list[str]:
    if key == "scenario_id":
        return ["sample"]
    if key == "sdc_pose":
        return ["sample", "pose"]
    if key == "input_2d":
        return ["sample", "channel", "row", "col"]
    if key == "input_3d":
        return ["sample", "t", "row", "col"]
    if key.startswith("gt_") and ndim - 1 in _GT_DIMS:
        return list(_GT_DIMS[ndim - 1])
    return ["sample"] + [f"{key}_dim{i}" for i in range(1, ndim)]


def array_attributes(key: str, meta: dict) -> dict:
    """The SPEC §5 attributes of a stored array (channel names, units, grid, frame, schema version)."""
    grid = meta.get("grid", {})
    base = {"schema_version": meta.get("schema_version"), "grid": grid.get("name") if isinstance(grid, dict) else grid}
    frame = "SDC frame: row down, col right, the SDC faces up (-row); see docs/GRIDS.md"
    if key == "input_2d":
        return {**base, "channels": list(ch.INPUT_2D_CHANNELS), "channel_units": list(ch.INPUT_2D_UNITS),
                "frame": frame, "pixels_per_meter": grid.get("pixels_per_meter") if isinstance(grid, dict) else None,
                "doc": "docs/SCHEMA.md"}
    if key == "input_3d":
        return {**base, "features": list(ch.INPUT_3D_FEATURES), "frame": frame,
                "meaning": "voxel codes: bit j = feature j; input_3d_coords = argwhere(codes) as (t, row, col), "
                           "input_3d_feats = the bits of the codes there", "doc": "docs/SCHEMA.md"}
    if key == "sdc_pose":
        return {**base, "fields": ["x", "y", "z", "yaw"], "units": ["m", "m", "m", "rad"], "frame": "world"}
    if key.startswith("gt_"):
        what = "backward flow (dx, dy) in output cells" if key.endswith("_flow") else "occupancy 0/1"
        return {**base, "meaning": what, "grid": "the 256 x 256 output grid, waypoint k = 1 s ... 8 s",
                "doc": "docs/SCHEMA.md"}
    return base


def _array_json(
    key: str, shape: list[int], dtype: str, inner: list[dict], fill, attrs: dict, layout: str = "sharded"
) -> dict:
    """An array's zarr.json; layout "sharded" (one shard file, an inner chunk per sample), "per_sample" (a chunk
    file per sample) or "one_chunk" (the whole array one chunk)."""
    ndim = len(shape)
    chunk = [1, *shape[1:]]
    codecs = ([{"name": "sharding_indexed", "configuration": {
        "chunk_shape": chunk, "codecs": inner,
        "index_codecs": [{"name": "bytes", "configuration": {"endian": "little"}}, {"name": "crc32c"}],
        "index_location": "end"}}] if layout == "sharded" else inner)
    return {"zarr_format": 3, "node_type": "array", "shape": shape, "data_type": dtype,
            "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": chunk if layout == "per_sample"
                                                                else shape}},
            "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
            "fill_value": fill, "codecs": codecs, "attributes": attrs, "dimension_names": _dims(key, ndim),
            "storage_transformers": []}


def _write_json(path: Path, doc: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(doc, separators=(",", ":"), allow_nan=False))  # compact: read by programs


def vlen_utf8(items: list[str]) -> bytes:
    """zarr v3's vlen-utf8 chunk of `items`."""
    out = [struct.pack("<I", len(items))]
    for s in items:
        b = s.encode("utf-8")
        out += [struct.pack("<I", len(b)), b]
    return b"".join(out)


def write_group_json(path: Path, attrs: dict | None = None) -> None:
    """A zarr v3 group node at directory `path`."""
    _write_json(Path(path) / "zarr.json", {"zarr_format": 3, "node_type": "group", "attributes": attrs or {}})


class ZarrShardWriter(ShardWriter):
    """Appends samples' chunks to a new zarr group at `path` (the caller renames it into place); `attrs` go into
    the group's attributes (ATTRS_KEY)."""

    def __init__(self, path: Path, attrs: dict):
        super().__init__(path)
        self.path.mkdir()
        self._attrs = attrs
        self._files: dict[str, object] = {}
        self._index: dict[str, list[tuple[int, int]]] = {}
        self._shapes: dict[str, tuple[list[int], str]] = {}
        self.count = 0

    def _spec(self, name: str, data: bytes) -> tuple[list[int], str]:
        key, _, ext = name.partition(".")
        if ext == ZARR_STRING_EXT:
            return [], "string"
        if ext == ZARR_POSE_EXT:
            return [4], "float64"
        header, _ = read_header(data)
        if header["kind"] == "voxel_planes":
            return [header["t"], header["h"], header["w"]], "uint8"
        if header["kind"] in ("raster", "raw"):
            return list(header["shape"]), np.dtype(header["dtype"]).name
        raise ValueError(f"sample key {key!r} is stored as a {header['kind']} blob, which a zarr array cannot hold "
                         "(a 3D input of non-binary features: use the webdataset format)")

    def members(self, values: Mapping[str, object]) -> dict[str, bytes]:
        return zarr_members(values)

    def append(self, members: dict[str, bytes], scenario_id: str) -> tuple[list[str], list[int]]:
        """Write one sample; returns (each member's file relative to the shard, its offset in that file)."""
        files, offsets = [], []
        for name, data in members.items():
            key = name.partition(".")[0]
            spec = self._spec(name, data)
            if key not in self._shapes:
                self._shapes[key] = spec
                if key not in PER_SAMPLE_KEYS:
                    rel = chunk_file(key, len(spec[0]) + 1)
                    (self.path / rel).parent.mkdir(parents=True, exist_ok=True)
                    self._files[key] = open(self.path / rel, "xb")
                    self._index[key] = []
            elif spec != self._shapes[key]:
                raise ValueError(f"{self.path}: {key} is {spec[1]}{spec[0]} here, {self._shapes[key][1]}"
                                 f"{self._shapes[key][0]} in the shard's first sample")
            if key in PER_SAMPLE_KEYS:
                rel = chunk_file(key, len(spec[0]) + 1, self.count)
                (self.path / rel).parent.mkdir(parents=True)
                with open(self.path / rel, "xb") as f:  # (the group is renamed into place only after close)
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                files.append(rel)
                offsets.append(0)
                continue
            f = self._files[key]
            off = f.tell()
            f.write(data)
            self._index[key].append((off, len(data)))
            files.append(chunk_file(key, len(spec[0]) + 1))
            offsets.append(off)
        self.count += 1
        return files, offsets

    def close(self) -> None:
        """Finish each array's shard file (index + CRC-32C), write the metadata, fsync."""
        meta = self._attrs.get("dataset", {})
        for key, (shape, dtype) in self._shapes.items():
            f = self._files.get(key)
            if f is not None:
                index = np.full((self.count, *[1] * len(shape), 2), MAX_UINT64, "<u8")
                index.reshape(self.count, 2)[:] = np.asarray(self._index[key], np.uint64)
                raw = index.tobytes()
                f.write(raw + struct.pack("<I", crc32c(raw)))
                f.flush()
                os.fsync(f.fileno())
                f.close()
            if dtype == "string":
                inner, fill = [{"name": "vlen-utf8"}], ""
            elif dtype == "float64" and key == "sdc_pose":
                inner, fill = [{"name": "bytes", "configuration": {"endian": "little"}}], 0.0
            else:
                inner, fill = (
                    [{"name": CODEC_NAME, "configuration": {"version": 2}}],
                    0 if dtype.startswith(("u", "i")) else 0.0,
                )
            layout = "sharded" if f is not None else "per_sample"
            _write_json(self.path / key / "zarr.json", _array_json(key, [self.count, *shape], dtype, inner, fill,
                                                                   array_attributes(key, meta), layout))
        if "input_2d" in self._shapes:  # the coordinate of the channel dimension
            names = list(ch.INPUT_2D_CHANNELS)
            _write_json(self.path / "channel" / "zarr.json",
                        _array_json("channel", [len(names)], "string", [{"name": "vlen-utf8"}], "", {},
                                    "one_chunk")
                        | {"dimension_names": ["channel"]})
            (self.path / "channel" / "c").mkdir(parents=True)
            write_bytes_atomic(self.path / "channel" / "c" / "0", vlen_utf8(names))
        write_group_json(self.path, {ATTRS_KEY: {**self._attrs, "count": self.count,
                                                 "members": self.member_names or []}})

    def abort(self) -> None:
        for f in self._files.values():
            f.close()


def read_shard_index(path: Path, count: int, ndim: int) -> np.ndarray:
    """uint64 [count, 2] (offset, nbytes) of the inner chunks of a shard file, CRC-checked (ShardError)."""
    size = os.path.getsize(path)
    nbytes = 16 * count + 4
    if size < nbytes:
        raise ShardError(f"zarr shard file of {size} bytes cannot hold an index of {count} chunks", path)
    with open(path, "rb") as f:
        tail = read_window(f.fileno(), path, size - nbytes, nbytes)
    raw, (crc,) = tail[:-4], struct.unpack("<I", tail[-4:])
    if crc32c(raw) != crc:
        raise ShardError("zarr shard index fails its CRC-32C", path)
    index = np.frombuffer(raw, "<u8").reshape(count, 2)
    if np.any(index[:, 0] + index[:, 1] > size - nbytes):
        raise ShardError("zarr shard index points beyond its chunks", path)
    return index


def iter_zarr_members(path: Path):
    """(index in shard, member name -> bytes, member name -> offset) per sample, from the shard's own indexes."""
    path = Path(path)
    try:
        doc = json.loads((path / "zarr.json").read_text())
    except FileNotFoundError:
        raise ShardError("zarr shard group missing or incomplete (no zarr.json)", path) from None
    except ValueError as e:
        raise ShardError(f"zarr.json is not JSON: {e}", path) from None
    attrs = (doc.get("attributes") or {}).get(ATTRS_KEY)
    if (
        not isinstance(attrs, dict)
        or not isinstance(attrs.get("count"), int)
        or not isinstance(attrs.get("members"), list)
    ):
        raise ShardError(f"not an occflow shard group (no {ATTRS_KEY!r} attribute with count and members)", path)
    count, names = attrs["count"], attrs["members"]
    sharded: dict[str, tuple[Path, np.ndarray]] = {}  # member -> (its shard file, that file's chunk index)
    per_sample: dict[str, tuple[str, int]] = {}  # member -> (array, its number of axes): a chunk file per sample
    for name in names:
        key = str(name).partition(".")[0]
        if not key or "/" in key or key.startswith("."):
            raise ShardError(f"member name {name!r} is not an array name", path)
        try:
            adoc = json.loads((path / key / "zarr.json").read_text())
            ndim = len(adoc["shape"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ShardError(f"array {key}: unreadable zarr.json ({e})", path) from None
        if adoc["shape"][:1] != [count]:
            raise ShardError(f"array {key} has shape {adoc['shape']}, the group holds {count} samples", path)
        if is_sharded(adoc):
            f = path / chunk_file(key, ndim)
            sharded[name] = (f, read_shard_index(f, count, ndim))
        else:
            per_sample[name] = (key, ndim)
    handles = {name: open(f, "rb") for name, (f, _) in sharded.items()}
    try:
        for i in range(count):
            members, offsets = {}, {}
            for name in names:
                if name in sharded:
                    f, index = sharded[name]
                    off, n = (int(v) for v in index[i])
                    members[name], offsets[name] = memoryview(read_window(handles[name].fileno(), f, off, n)), off
                else:
                    key, ndim = per_sample[name]
                    members[name], offsets[name] = memoryview(_read_chunk_file(path / chunk_file(key, ndim, i))), 0
            yield i, members, offsets
    finally:
        for h in handles.values():
            h.close()


def _read_chunk_file(path: Path) -> bytes:
    """A per-sample chunk file's bytes (ShardError when it is missing)."""
    try:
        with open(path, "rb") as f:
            return read_window(f.fileno(), path, 0, os.fstat(f.fileno()).st_size)
    except FileNotFoundError:
        raise ShardError("zarr chunk file of a sample is missing", path) from None
