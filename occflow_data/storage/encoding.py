"""The sample encoding shared by both shard formats: a sample is a few named members of bytes (docs/ENCODING.md).

Members, in this order: ``scenario_id.json``, ``sdc_pose.npy``, ``input_2d.ofb``, ``input_3d.ofb`` (both 3D keys),
one ``<key>.ofb`` per ground-truth key, then any other key (``.ofb`` for 4-byte arrays, ``.npy`` for other arrays,
``.json`` for everything else). ``.npy`` is numpy's format read with allow_pickle=False; ``.ofb`` is the occflow
blob: b"OFB1", uint32 LE header length, a UTF-8 JSON header, then the zstd parts its groups list.
"""

from __future__ import annotations

import io
import json
import struct
from collections.abc import Collection, Iterable, Mapping

import numpy as np

from ..errors import ShardError
from ..lazy_zeros import lazy_zeros
from ..schema import channels as ch
from ..schema.voxels import CODE_FEATURES, voxels_from_codes
from .codecs import ONE_BITS, compress, decode_group, decompress, encode_group, shuffle_bytes, unshuffle_bytes
from .packed import PACKED_3D_KEY, pack_raster, pack_voxel_codes

ENCODING_NAME = "occflow-ofb"
ENCODING_VERSION = 1
MAGIC = b"OFB1"
INPUT_3D_KEYS = ("input_3d_coords", "input_3d_feats")
INPUT_3D_MEMBER = "input_3d.ofb"
ROAD_3D_FEATURES = (3, 4, 5)  # road centre, road edge, other road: repeated at every t (SPEC §5)


def _input_2d_groups() -> list[list[int]]:
    """Channel groups of the 98-channel input: occupancy bits, per-step attribute tuples, box size, road, lane dir."""
    groups = [list(range(ch.VEHICLE_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.stop))]
    for t in ch.HISTORY:
        groups.append([ch.Z.start + t, ch.VELOCITY_X.start + t, ch.VELOCITY_Y.start + t, ch.SPEED.start + t])
    groups.append([ch.WIDTH, ch.HEIGHT, ch.LENGTH])
    groups.append(list(range(ch.ROAD_ALL, ch.TRAFFIC_LIGHTS.stop)))
    groups.append([ch.LANE_DIR_COS, ch.LANE_DIR_SIN])
    return groups


INPUT_2D_GROUPS = _input_2d_groups()
assert sorted(sum(INPUT_2D_GROUPS, [])) == list(range(len(ch.INPUT_2D_CHANNELS)))


def encoding_metadata() -> dict:
    """What metadata.json records about the encoding."""
    return {
        "name": ENCODING_NAME,
        "version": ENCODING_VERSION,
        "doc": "docs/ENCODING.md",
        "members": "scenario_id.json, sdc_pose.npy, input_2d.ofb, input_3d.ofb, <gt key>.ofb",
        "input_2d_groups": INPUT_2D_GROUPS,
    }


# -- the .ofb container -----------------------------------------------------------------------------------------


def pack_blob(header: dict, parts: list[bytes]) -> bytes:
    """MAGIC | u32 header length | JSON header (with part sizes) | parts."""
    head = json.dumps({**header, "parts": [len(p) for p in parts]}, separators=(",", ":")).encode()
    return b"".join([MAGIC, struct.pack("<I", len(head)), head, *parts])


def unpack_blob(blob: bytes | memoryview) -> tuple[dict, list[memoryview]]:
    """Inverse of pack_blob; raises ValueError on a malformed blob."""
    mv = memoryview(blob)
    if bytes(mv[:4]) != MAGIC or len(mv) < 8:
        raise ValueError(f"not an occflow blob (magic {bytes(mv[:4])!r}, expected {MAGIC!r})")
    (hlen,) = struct.unpack("<I", mv[4:8])
    header = json.loads(bytes(mv[8 : 8 + hlen]))
    parts, pos = [], 8 + hlen
    for n in header["parts"]:
        parts.append(mv[pos : pos + n])
        pos += n
    if pos != len(mv):
        raise ValueError(f"occflow blob has {len(mv)} bytes, its header describes {pos}")
    return header, parts


# -- raster arrays (channel groups) ------------------------------------------------------------------------------


def _as_channels(a: np.ndarray, channel_axis: int | None) -> np.ndarray:
    """uint32 [C, P] view (or copy for the last axis) of a 4-byte array."""
    u = np.ascontiguousarray(a).view(np.uint32)
    if channel_axis is None:
        return u.reshape(1, -1)
    if channel_axis == 0:
        return u.reshape(u.shape[0], -1)
    return u.reshape(-1, u.shape[-1]).T


def encode_raster(a: np.ndarray, channel_axis: int | None = None, groups: list[list[int]] | None = None) -> bytes:
    """Encode a 4-byte array as channel groups (default: each channel of `channel_axis` alone, or one group)."""
    x = _as_channels(a, channel_axis)
    if groups is None:
        groups = [list(range(x.shape[0]))] if channel_axis == -1 or channel_axis is None else [[i] for i in range(x.shape[0])]
    descs, parts = [], []
    for rows in groups:
        sub = x[rows[0] : rows[-1] + 1] if rows == list(range(rows[0], rows[-1] + 1)) else x[rows]
        desc, p = encode_group(np.ascontiguousarray(sub))
        descs.append({"rows": rows, "nparts": len(p), **desc})
        parts += p
    header = {"kind": "raster", "dtype": a.dtype.str, "shape": list(a.shape), "channel_axis": channel_axis, "groups": descs}
    return pack_blob(header, parts)


def _decode_raster(header: dict, parts: list[memoryview], out: np.ndarray | None = None) -> np.ndarray:
    shape, dtype = tuple(header["shape"]), np.dtype(header["dtype"])
    if out is None:
        out = lazy_zeros(shape, dtype)
    elif out.shape != shape or out.dtype != dtype or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(f"output buffer {out.dtype}{list(out.shape)} does not fit the stored {dtype}{list(shape)} (C-contiguous, writable)")
    axis = header["channel_axis"]
    u = out.view(np.uint32)
    x = u.reshape(1, -1) if axis is None else (u.reshape(u.shape[0], -1) if axis == 0 else u.reshape(-1, u.shape[-1]).T)
    k = 0
    for g in header["groups"]:
        decode_group(g, parts[k : k + g["nparts"]], x, g["rows"])
        k += g["nparts"]
    return out


def _encode_raw(a: np.ndarray) -> bytes:
    return pack_blob({"kind": "raw", "dtype": a.dtype.str, "shape": list(a.shape)}, [compress(np.ascontiguousarray(a))])


def _decode_raw(header: dict, parts: list[memoryview]) -> np.ndarray:
    return np.frombuffer(decompress(parts[0]), np.dtype(header["dtype"])).reshape(header["shape"]).copy()


# -- the sparse 3D input -----------------------------------------------------------------------------------------


def _decode_voxel_codes(header: dict, parts: list[memoryview], packed: bool = False):
    t_n, h, w = header["t"], header["h"], header["w"]
    p = h * w
    road = np.frombuffer(decompress(parts[0]), np.uint8).reshape(p)
    agents = np.frombuffer(decompress(parts[1]), np.uint8).reshape(t_n, p)
    # Pixels with a voxel at some step (raster order), then each step's codes there: voxels are sorted by (t, row, col).
    union = np.bitwise_or.reduce(agents, axis=0)
    union |= road
    pixels = np.flatnonzero(union != 0)  # nonzero() over bools is several times faster than over integers
    codes = np.take(agents, pixels, axis=1)
    codes |= road[pixels]
    if codes.size and int(codes.max()) >= len(CODE_FEATURES):
        raise ValueError(f"voxel code {int(codes.max())} has bits beyond the {CODE_FEATURES.shape[1]} features")
    if packed:
        return pack_voxel_codes(codes, pixels, h, w)
    return voxels_from_codes(codes, pixels, w)


def _try_voxel_codes(coords: np.ndarray, feats: np.ndarray) -> bytes | None:
    """Per-pixel 6-bit feature codes: road (bits 3-5) once, agents (bits 0-2) per t; None unless that is exact."""
    if coords.dtype != np.int32 or feats.dtype != np.float32 or coords.ndim != 2 or coords.shape[1:] != (3,):
        return None
    if feats.shape != (len(coords), 6) or len(coords) == 0 or coords.min() < 0:
        return None
    fb = feats.view(np.uint32)
    ones = fb == ONE_BITS
    if np.count_nonzero(ones) != np.count_nonzero(fb):
        return None
    t_n, h, w = (int(v) + 1 for v in coords.max(axis=0))
    lin = coords[:, 1].astype(np.int64) * w + coords[:, 2]
    code = (ones.astype(np.uint8) << np.arange(6, dtype=np.uint8)).sum(axis=1, dtype=np.uint8)
    agents = np.zeros((t_n, h * w), np.uint8)
    road = np.zeros(h * w, np.uint8)
    agents[coords[:, 0], lin] = code & 0b000111
    road[lin] |= code & 0b111000
    parts = [compress(road), compress(agents)]
    header = {"kind": "voxel_codes", "t": t_n, "h": h, "w": w}
    c2, f2 = _decode_voxel_codes(header, [memoryview(p) for p in parts])
    if not (np.array_equal(c2, coords) and np.array_equal(f2.view(np.uint32), fb)):
        return None  # unsorted, duplicated, all-zero voxels or road that changes with t
    return pack_blob(header, parts)


def encode_input_3d(coords: np.ndarray, feats: np.ndarray) -> bytes:
    """The 3D input: road feature codes once + agent codes per t when exact, else the two tables byte-shuffled."""
    blob = _try_voxel_codes(coords, feats)
    if blob is not None:
        return blob
    header = {
        "kind": "voxel_table",
        "coords": [coords.dtype.str, list(coords.shape)],
        "feats": [feats.dtype.str, list(feats.shape)],
    }
    parts = [compress(np.ascontiguousarray(coords).tobytes()), compress(np.ascontiguousarray(feats).tobytes())]
    if coords.dtype.itemsize == 4 and feats.dtype.itemsize == 4 and coords.ndim == feats.ndim == 2:
        header["shuffled"] = True
        parts = [compress(shuffle_bytes(np.ascontiguousarray(coords.T))), compress(shuffle_bytes(np.ascontiguousarray(feats.T)))]
    return pack_blob(header, parts)


def _decode_voxel_table(header: dict, parts: list[memoryview]) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for (dtype, shape), part in zip((header["coords"], header["feats"]), parts):
        if header.get("shuffled"):
            n = int(np.prod(shape))
            a = unshuffle_bytes(decompress(part), n).view(np.dtype(dtype)).reshape(shape[::-1]).T.copy()
        else:
            a = np.frombuffer(decompress(part), np.dtype(dtype)).reshape(shape).copy()
        out.append(a)
    return out[0], out[1]


# -- samples <-> members -----------------------------------------------------------------------------------------


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def _member_order(key: str) -> tuple[int, str]:
    fixed = {"scenario_id": 0, "sdc_pose": 1, "input_2d": 2, "input_3d_coords": 3, "input_3d_feats": 3}
    return (fixed.get(key, 4 if key.startswith("gt_") else 5), key)


def encode_sample(sample: Mapping) -> dict[str, bytes]:
    """Member name -> bytes, in the canonical member order."""
    members: dict[str, bytes] = {}
    for key in sorted(sample, key=_member_order):
        v = sample[key]
        if "." in key or "/" in key:
            raise ValueError(f"sample key {key!r} must not contain '.' or '/'")
        if key in INPUT_3D_KEYS:
            if INPUT_3D_MEMBER not in members:
                missing = [k for k in INPUT_3D_KEYS if k not in sample]
                if missing:
                    raise ValueError(f"sample has one of {INPUT_3D_KEYS} but lacks {missing}")
                members[INPUT_3D_MEMBER] = encode_input_3d(sample["input_3d_coords"], sample["input_3d_feats"])
        elif key == "input_2d" and isinstance(v, np.ndarray) and v.dtype == np.float32 and v.ndim == 3:
            groups = INPUT_2D_GROUPS if v.shape[0] == len(ch.INPUT_2D_CHANNELS) else None
            members["input_2d.ofb"] = encode_raster(v, channel_axis=0, groups=groups)
        elif isinstance(v, np.ndarray):
            if v.dtype.hasobject:
                raise ValueError(f"sample key {key!r} is an object array; only numeric arrays can be stored")
            if key == "sdc_pose":
                members[f"{key}.npy"] = _npy_bytes(v)
            elif v.dtype.itemsize != 4 or v.size == 0:
                members[f"{key}.ofb"] = _encode_raw(v)
            else:
                axis = -1 if key.endswith("_flow") and v.ndim >= 2 else None
                members[f"{key}.ofb"] = encode_raster(v, channel_axis=axis)
        else:
            members[f"{key}.json"] = json.dumps(v).encode()
    return members


def member_keys(member: str) -> tuple[str, ...]:
    """The sample keys a member decodes to."""
    if member == INPUT_3D_MEMBER:
        return INPUT_3D_KEYS
    return (member.rsplit(".", 1)[0],)


def members_for(member_names: Iterable[str], columns: Iterable[str] | None) -> list[str]:
    """The members needed to decode `columns` (all when None); ValueError naming unknown columns."""
    names = list(member_names)
    if columns is None:
        return names
    wanted = set(columns)
    chosen = [m for m in names if wanted & set(member_keys(m))]
    known = {k for m in names for k in member_keys(m)}
    if wanted - known:
        raise ValueError(f"unknown columns {sorted(wanted - known)}; this dataset has {sorted(known)}")
    return chosen


def decode_member(
    name: str, data: bytes | memoryview, out: Mapping[str, np.ndarray] | None = None, packed: Collection[str] = ()
) -> dict:
    """Decode one member to its sample keys.

    Args:
        out: for raster members, an all-zero C-contiguous array per key (of the stored dtype and shape) to decode into
            instead of a new one; other keys ignore it.
        packed: raster keys to give as `PackedRaster` (their non-zero entries) instead of dense arrays, and
            "input_3d" to give the 3D input as `PackedVoxels` under that key (when stored as voxel codes).
    """
    ext = name.rsplit(".", 1)[-1]
    if ext == "json":
        return {member_keys(name)[0]: json.loads(bytes(data))}
    if ext == "npy":
        return {member_keys(name)[0]: np.load(io.BytesIO(bytes(data)), allow_pickle=False)}
    if ext != "ofb":
        raise ValueError(f"unknown member type {name!r}; expected .json, .npy or .ofb")
    header, parts = unpack_blob(data)
    kind = header["kind"]
    if kind == "raster":
        key = member_keys(name)[0]
        if key in packed:
            return {key: pack_raster(header, parts)}
        return {key: _decode_raster(header, parts, None if out is None else out.get(key))}
    if kind == "raw":
        return {member_keys(name)[0]: _decode_raw(header, parts)}
    if kind == "voxel_codes" and PACKED_3D_KEY in packed:
        return {PACKED_3D_KEY: _decode_voxel_codes(header, parts, packed=True)}
    if kind in ("voxel_codes", "voxel_table"):  # (a voxel table is never packed: its features need not be codes)
        coords, feats = (_decode_voxel_codes if kind == "voxel_codes" else _decode_voxel_table)(header, parts)
        return {"input_3d_coords": coords, "input_3d_feats": feats}
    raise ValueError(f"unknown blob kind {kind!r} in member {name!r}")


def decode_sample(
    members: Mapping[str, bytes | memoryview],
    columns: Iterable[str] | None = None,
    where: str = "",
    out: Mapping[str, np.ndarray] | None = None,
    packed: Collection[str] = (),
) -> dict:
    """Decode members to a sample dict (only `columns` when given); ShardError naming `where` on bad bytes.

    `out` maps keys to all-zero arrays to decode into (e.g. rows of a batch buffer, so a collate need not copy);
    it applies to raster keys (input_2d, gt_*), and a buffer that does not fit the stored array is a ShardError.
    Raster keys in `packed` come as `PackedRaster` (non-zero entries only; `.dense()` gives the array); with
    "input_3d" in `packed` and the 3D input stored as voxel codes, key "input_3d" holds `PackedVoxels` instead of
    input_3d_coords and input_3d_feats.
    """
    cols = None if columns is None else set(columns)
    sample: dict = {}
    for name in members_for(members, cols):
        try:
            sample.update(decode_member(name, members[name], out, packed))
        except ShardError:
            raise
        except Exception as e:  # any malformed byte surfaces as one named error
            raise ShardError(f"cannot decode member {name!r}: {type(e).__name__}: {e}", where or None) from e
    if cols is not None:
        sample = {k: v for k, v in sample.items() if k in cols or (k == PACKED_3D_KEY and cols & set(INPUT_3D_KEYS))}
    return sample
