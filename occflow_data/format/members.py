"""A sample as stored: its members, in both shard formats (docs/ENCODING.md, "Members").

Every array key is one `.ofb` blob (arrays.py), the same bytes in a zarr chunk and a tar member; the two small
keys take each format's own plain form: in a tar `scenario_id.json` (a JSON string) and `sdc_pose.npy` (numpy's
format, read with allow_pickle=False), in zarr a vlen-utf8 string chunk and a little-endian float64 chunk.
Nothing is ever pickled.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.lib import format as npy_format

from ..errors import ShardError
from . import checks
from ..schema.sample import has_ground_truth
from .blob import BlobError, ShardBlobError
from .arrays import INPUT_3D, INPUT_3D_KEYS, decode_blob, encode_array, member_keys, members_for
from .packed_arrays import PACKED_3D_KEY
from .read_plan import ALL, ReadPlan

ZARR_STRING_EXT = "vlen"  # zarr's vlen-utf8 chunk of one string
ZARR_POSE_EXT = "f8"  # zarr's bytes codec chunk of one little-endian float64 row
SDC_POSE_SHAPE = (4,)
MAX_ID_BYTES = 4096
MAX_JSON_BYTES = 1 << 20  # a JSON member of any other key (a sample's extra values)


def _order(key: str) -> tuple[int, str]:
    fixed = {"scenario_id": 0, "sdc_pose": 1, "input_2d": 2, INPUT_3D: 3}
    return fixed.get(key, 4 if key.startswith("gt_") else 5), key


@dataclass(frozen=True)
class EncodedSample:
    """A sample as a shard container takes it: key -> stored value in member order (encode_values), whether it
    carries ground truth, and the manifest's counts (num_agents, num_voxels; -1: unknown)."""

    values: dict[str, object]
    has_ground_truth: bool
    counts: dict[str, int]


def encode_sample(sample, size: int | None = None) -> EncodedSample:
    """An EncodedSample of a SPEC §5 dict, or of any sample that encodes itself (`sample.encode(size)`, as the
    rasterizer's CompactSample does: occflow_data.raster.compact_encoding), or `sample` itself if already encoded.

    A SPEC dict does not carry num_agents (what its rasterizer drew): its writer passes it in the manifest's extra
    columns, or it stays -1.
    """
    if isinstance(sample, EncodedSample):
        return sample
    if isinstance(sample, Mapping):
        coords = sample.get("input_3d_coords")
        counts = {"num_agents": -1, "num_voxels": -1 if coords is None else int(len(coords))}
        return EncodedSample(encode_values(sample, size), has_ground_truth(sample), counts)
    return sample.encode(size)


def sample_has_ground_truth(sample) -> bool:
    """Whether a sample (a SPEC dict, an EncodedSample or a sample that encodes itself) carries ground truth
    (False: test split, inputs only)."""
    return has_ground_truth(sample) if isinstance(sample, Mapping) else bool(sample.has_ground_truth)


def encode_values(sample: Mapping, size: int | None = None) -> dict[str, object]:
    """Key -> stored value of a SPEC §5 sample, in member order: the scenario id (str), sdc_pose (float64 [4]), a
    blob (bytes) per array key (INPUT_3D for the 3D pair) and the JSON value of any other key. `size`: the grid's
    H = W (fixes the 3D input's grid). A sample that encodes itself (encode_sample) gives its own values."""
    if not isinstance(sample, Mapping):
        return encode_sample(sample, size).values
    out: dict[str, object] = {}
    keys = [k for k in sample if k not in INPUT_3D_KEYS] + ([INPUT_3D] if set(INPUT_3D_KEYS) & set(sample) else [])
    for key in sorted(keys, key=_order):
        if "." in key or "/" in key or key.startswith("_"):
            raise ValueError(f"sample key {key!r} must not contain '.' or '/' or start with '_'")
        if key == INPUT_3D:
            missing = [k for k in INPUT_3D_KEYS if k not in sample]
            if missing:
                raise ValueError(f"sample has one of {INPUT_3D_KEYS} but lacks {missing}")
            out[key] = encode_array(key, (sample["input_3d_coords"], sample["input_3d_feats"]), size)
            continue
        v = sample[key]
        if key == "sdc_pose":
            v = np.asarray(v)
            if v.dtype != np.float64 or v.shape != SDC_POSE_SHAPE:
                raise ValueError(f"sdc_pose must be float64 {list(SDC_POSE_SHAPE)}, got {v.dtype}{list(v.shape)}")
            out[key] = v
        elif key == "scenario_id":
            if not isinstance(v, str):
                raise ValueError(f"scenario_id must be a str, got {type(v).__name__}")
            out[key] = v
        elif isinstance(v, np.ndarray):
            out[key] = encode_array(key, v, size)
        else:
            json.dumps(v)  # TypeError for what JSON cannot hold
            out[key] = v
    return out


# -- webdataset members ------------------------------------------------------------------------------------------


def npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def tar_members(values: Mapping[str, object]) -> dict[str, bytes]:
    """Tar member suffix -> bytes (scenario_id.json, sdc_pose.npy, <key>.ofb, <key>.json)."""
    out = {}
    for key, v in values.items():
        if key == "sdc_pose":
            out["sdc_pose.npy"] = npy_bytes(v)
        elif isinstance(v, bytes):
            out[f"{key}.ofb"] = v
        else:
            out[f"{key}.json"] = json.dumps(v).encode()
    return out


# -- zarr chunks -------------------------------------------------------------------------------------------------


def vlen_utf8_chunk(text: str) -> bytes:
    """zarr v3's vlen-utf8 encoding of a one-string chunk: u32 count, then u32 length + UTF-8 bytes per item."""
    b = text.encode("utf-8")
    return struct.pack("<II", 1, len(b)) + b


def zarr_members(values: Mapping[str, object]) -> dict[str, bytes]:
    """zarr member (array name + '.' + chunk kind) -> chunk bytes; ValueError for keys zarr arrays cannot hold."""
    out = {}
    for key, v in values.items():
        if key == "scenario_id":
            out[f"scenario_id.{ZARR_STRING_EXT}"] = vlen_utf8_chunk(v)
        elif key == "sdc_pose":
            out[f"sdc_pose.{ZARR_POSE_EXT}"] = np.ascontiguousarray(v, "<f8").tobytes()
        elif isinstance(v, bytes):
            out[f"{key}.ofb"] = v
        else:
            raise ValueError(f"sample key {key!r} holds a {type(v).__name__}; a zarr shard stores arrays only")
    return out


# -- decoding ----------------------------------------------------------------------------------------------------


def _decode_vlen(data: bytes | memoryview) -> str:
    mv = memoryview(data)
    if len(mv) < 8:
        raise BlobError("string chunk is too short")
    count, n = struct.unpack_from("<II", mv, 0)
    if count != 1 or n > MAX_ID_BYTES or 8 + n != len(mv):
        raise BlobError(f"string chunk holds {count} items of {n} bytes in {len(mv)}")
    try:
        return bytes(mv[8:]).decode("utf-8")
    except UnicodeDecodeError as e:
        raise BlobError(f"string chunk is not UTF-8: {e}") from None


def _decode_json(key: str, data: bytes | memoryview):
    limit = 6 * MAX_ID_BYTES + 2 if key == "scenario_id" else MAX_JSON_BYTES  # (\uXXXX: 6 characters each)
    if len(data) > limit:
        raise BlobError(f"{key}.json has {len(data)} bytes, more than the {limit} allowed")
    try:
        value = json.loads(bytes(data))
    except (ValueError, RecursionError) as e:  # (UnicodeDecodeError is a ValueError)
        raise BlobError(f"{key}.json is not JSON: {type(e).__name__}: {str(e)[:200]}") from None
    if key == "scenario_id" and not isinstance(value, str):
        raise BlobError(f"scenario_id.json holds a {type(value).__name__}, not a string")
    return value


_NPY_HEADERS = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0,
                (3, 0): npy_format.read_array_header_2_0}


def _decode_npy(key: str, data: bytes | memoryview) -> np.ndarray:
    """A `.npy` member, its header checked first: no objects (never unpickled), exactly the bytes it declares,
    sdc_pose float64 [4]."""
    raw = bytes(data)
    fp = io.BytesIO(raw)
    try:
        version = npy_format.read_magic(fp)
        shape, _, dtype = _NPY_HEADERS[version](fp, max_header_size=10000)
    except (ValueError, KeyError, TypeError, SyntaxError, EOFError) as e:
        raise BlobError(f"{key}.npy has no valid npy header: {str(e)[:200]}") from None
    if dtype.hasobject or len(shape) > checks.MAX_NDIM:
        raise BlobError(f"{key}.npy holds {dtype}{list(shape)}, not a numeric array")
    if key == "sdc_pose" and (dtype != np.float64 or tuple(shape) != SDC_POSE_SHAPE):
        raise BlobError(f"sdc_pose.npy holds {dtype}{list(shape)}, expected float64 {list(SDC_POSE_SHAPE)}")
    if fp.tell() + math.prod(shape) * dtype.itemsize != len(raw):
        raise BlobError(f"{key}.npy has {len(raw) - fp.tell()} data bytes, its header declares {dtype}{list(shape)}")
    return np.load(io.BytesIO(raw), allow_pickle=False)


def decode_member(name: str, data: bytes | memoryview, plan: ReadPlan = ALL,
                  out: Mapping[str, np.ndarray] | None = None, written: Mapping[str, list] | None = None) -> dict:
    """Decode one member to its sample keys as `plan` reads them (its columns aside); BlobError for any bytes that
    are not what the member must hold.

    Args:
        out: for raster keys, an all-zero C-contiguous array (stored dtype, output shape) to decode into.
        written: raster key -> a list that collects where its decode stored values (arrays.clear_written).
    """
    key, _, ext = name.partition(".")
    if ext == "json":
        return {key: _decode_json(key, data)}
    if ext == "npy":
        return {key: _decode_npy(key, data)}
    if ext == ZARR_STRING_EXT:
        return {key: _decode_vlen(data)}
    if ext == ZARR_POSE_EXT:
        if len(data) != 8 * SDC_POSE_SHAPE[0]:
            raise BlobError(f"{name} has {len(data)} bytes, expected {8 * SDC_POSE_SHAPE[0]}")
        return {key: np.frombuffer(bytes(data), "<f8").astype(np.float64)}
    if ext != "ofb":
        raise BlobError(f"unknown member type {name[:100]!r} (an occflow sample holds .ofb, .json and .npy members)")
    return decode_blob(key, data, plan, None if out is None else out.get(key),
                       None if written is None else written.get(key))


def decode_members(members: Mapping[str, bytes | memoryview], plan: ReadPlan = ALL, where: str = "",
                   out: Mapping[str, np.ndarray] | None = None, written: Mapping[str, list] | None = None) -> dict:
    """The decode stage of every reader: a sample dict from its members as `plan` reads them (only its columns);
    ShardBlobError (a ShardError and a BlobError) naming `where` on bad bytes. See decode_member for `out` and
    `written`.

    `members` is a sample as its read stage groups it, member name -> bytes; as webdataset groups a tar sample it may
    also hold "__url__" (the shard) and "__key__" (the sample there), which name it when `where` is not given
    (a stored key never starts with '_')."""
    if any(name.startswith("__") for name in members):
        if not where:
            where = f"{members.get('__url__')}: sample {members.get('__key__')!r}"
        members = {name: data for name, data in members.items() if not name.startswith("__")}
    cols = None if plan.columns is None else set(plan.columns)
    sample: dict = {}
    for name in members_for(members, cols):
        try:
            sample.update(decode_member(name, members[name], plan, out, written))
        except ShardError:
            raise
        except MemoryError:
            raise
        except Exception as e:  # any malformed byte surfaces as one named error
            reason = str(e) if isinstance(e, BlobError) else f"{type(e).__name__}: {e}"
            raise ShardBlobError(f"cannot decode member {name!r}: {reason}", where or None) from e
    if cols is not None:
        sample = {k: v for k, v in sample.items()
                  if k in cols or (k == PACKED_3D_KEY and cols & {INPUT_3D, *INPUT_3D_KEYS})}
    return sample


def member_order(names: Iterable[str]) -> list[str]:
    """Member names in canonical order."""
    return sorted(names, key=lambda n: _order(n.split(".", 1)[0]))


__all__ = ["decode_member", "decode_members", "encode_values", "member_keys", "tar_members", "zarr_members"]
