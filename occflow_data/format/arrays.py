"""The array kinds of the sample format both shard containers share: one `.ofb` blob per array key
(docs/ENCODING.md).

A blob (blob.py) holds one array of one sample: `raster` (input_2d, gt_*, any 4-byte array: channel groups of
groups.py), `voxel_planes` (the 3D input as bit planes of voxel feature codes), `voxel_table` (an exact fallback
for 3D inputs that are not 0/1 features) or `raw` (any other numeric array). The zarr codec decodes a chunk
from these bytes and the webdataset handler a member: they are the same bytes.

Two encoders give the same layouts: this module's, from SPEC §5 arrays (any input, each group's smallest exact
codec), and the rasterizer's (occflow_data.raster.compact_encoding, built on this one), from its compact layers,
which never makes or scans the dense input_2d.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from ..schema import channels as ch
from ..schema.grids import NUM_HISTORY_STEPS
from ..schema.voxels import NUM_FEATURES, voxels_from_codes
from . import checks
from .blob import BlobError, blob_errors, compress, pack_blob, shuffle_bytes, unpack_blob
from .budget import (
    INPUT_3D,
    INPUT_3D_KEYS,
    MAX_ELEMENTS,
    MAX_OTHER_BYTES,
    RASTER_KEYS_DTYPE,
    expected_shape,
    is_schema_raster,
    part_budget,
)
from .groups import (
    ONE_BITS,
    GroupCodec,
    Parts,
    Ratio,
    check_groups,
    decode_group,
    encode_dense_group,
    group_rows,
    set_bits,
    smallest_int,
    smallest_uint,
)
from .packed_arrays import PackedRaster, is_raster_key, pack_voxel_codes
from .read_plan import ALL, ReadPlan

ENCODING_NAME = "occflow-ofb"
ENCODING_VERSION = 2
ROAD_CODE_BITS = (3, 4, 5)  # road centre, road edge, other road: the same at every t
RASTER_KINDS = "iufSUV"  # numpy kinds of the 4-byte arrays a raster blob holds (encode_array)
RAW_KINDS = "biufcmMSUV"  # numpy kinds of the arrays a raw blob holds: anything but objects


def _input_2d_groups() -> list[list[int]]:
    """Channel groups of the 98-channel input: occupancy, per-step attribute tuples, box size, road, lane dir."""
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
    return {"name": ENCODING_NAME, "version": ENCODING_VERSION, "doc": "docs/ENCODING.md",
            "input_2d_groups": INPUT_2D_GROUPS}


# -- raster blobs ------------------------------------------------------------------------------------------------


def _channels_view(u: np.ndarray, channel_axis: int | None) -> np.ndarray:
    """uint32 [C, P] view (channels first / whole) or transposed view (channels last) of a 4-byte array."""
    if channel_axis is None:
        return u.reshape(1, -1)
    if channel_axis == 0:
        return u.reshape(u.shape[0], -1)
    return u.reshape(-1, u.shape[-1]).T


def _geometry(shape: Sequence[int], channel_axis: int | None) -> tuple[int, int]:
    """(channels, pixels per channel) of a raster header."""
    size = math.prod(shape)
    if channel_axis is None:
        return 1, size
    c = shape[0] if channel_axis == 0 else shape[-1]
    return c, (size // c if c else 0)


def encode_raster(a: np.ndarray, channel_axis: int | None = None, groups: list[list[int]] | None = None) -> bytes:
    """A 4-byte array as channel groups, each with its smallest exact codec (default: one group per channel of
    a channels-first array, the whole array for channels last or none)."""
    x = _channels_view(np.ascontiguousarray(a).view(np.uint32), channel_axis)
    if groups is None:
        groups = [list(range(x.shape[0]))] if channel_axis in (-1, None) else [[i] for i in range(x.shape[0])]
    parts: list[bytes] = []
    descs = []
    for rows in groups:
        contiguous = rows == list(range(rows[0], rows[-1] + 1))
        sub = np.ascontiguousarray(x[rows[0] : rows[-1] + 1] if contiguous else x[rows])
        descs.append(encode_dense_group(rows, sub, parts))
    header = {"kind": "raster", "dtype": a.dtype.str, "shape": list(a.shape), "channel_axis": channel_axis,
              "groups": descs}
    return pack_blob(header, parts)


def raster_meta(header: dict) -> tuple[tuple[int, ...], np.dtype, int | None, int, int]:
    dtype = checks.dtype_of(header.get("dtype"), "raster", RASTER_KINDS, 4)
    shape = checks.shape_of(header.get("shape"), "raster", MAX_ELEMENTS)
    axis = header.get("channel_axis")
    if not (axis is None or (checks.is_int(axis) and axis in (0, -1))) or (axis is not None and not shape):
        raise BlobError(f"raster of {dtype} with channel axis {axis!r} is not stored this way")
    c, p = _geometry(shape, axis)
    return shape, dtype, axis, c, p


def _budget(c: int, p: int) -> int:
    """Bytes the parts of a C x P raster may inflate to (budget.part_budget of its 4-byte values)."""
    return part_budget(4 * c * p)


def _selection(c: int, channels: Sequence[int] | None, zero_others: bool) -> tuple[np.ndarray | None, int]:
    """(output row of every stored row, -1 where not read; None when all are read in place, output channels)."""
    if channels is None:
        return None, c
    sel = np.asarray(channels)
    if sel.ndim != 1 or (sel.size and sel.dtype.kind not in "iu"):
        raise BlobError(f"channels {str(channels)[:80]} are not a list of channel indices")
    if sel.size and (int(sel.min()) < 0 or int(sel.max()) >= c):
        raise BlobError(f"channels {str(list(channels))[:80]} outside the raster's {c}")
    order = np.full(c, -1, np.int32 if c < 1 << 31 else np.int64)
    order[sel] = sel if zero_others else np.arange(len(sel))
    if np.count_nonzero(order >= 0) != len(sel):
        raise BlobError(f"channels {str(list(channels))[:80]} repeat")
    return order, c if zero_others else len(sel)


def _wanted(rows: list[int], order: np.ndarray | None) -> np.ndarray | None:
    """Positions in a group's rows of the rows a selection reads (None: all of them)."""
    return None if order is None else np.flatnonzero(order[np.asarray(rows, np.int64)] >= 0)


def _raster_reading(header: dict, channels: Sequence[int] | None, zero_others: bool,
                    expect_shape: Sequence | None) -> tuple:
    """What a read of a raster blob makes: (output shape, dtype, channel axis, stored C, P, checked groups, output
    row of every stored row or None, the stored rows' row mapping or None when rows stay in place)."""
    shape, dtype, axis, c, p = raster_meta(header)
    checks.check_shape(shape, expect_shape, "raster")
    if channels is not None and axis is None:
        raise BlobError("channels selected in a raster without a channel axis")
    groups = check_groups(header.get("groups"), c)
    order, out_c = _selection(c, channels, zero_others)
    row_of = None if zero_others else order
    if row_of is not None:
        shape = (out_c, *shape[1:]) if axis == 0 else (*shape[:-1], out_c)
    return shape, dtype, axis, c, p, groups, order, row_of


def decode_raster(header: dict, parts: list, out: np.ndarray | None = None, channels: Sequence[int] | None = None,
                  expect_shape: Sequence | None = None, zero_others: bool = False,
                  written: list | None = None) -> np.ndarray:
    """The array of a raster blob; only `channels` (of the channel axis, in that order) when given, or with
    `zero_others` all channels with only `channels` decoded (the others +0.0).

    Args:
        out: an all-zero C-contiguous writable array of the output's dtype and shape to decode into.
        expect_shape: BlobError unless the stored shape fits this (checks.check_shape: what the reader knows the
            array must be).
        written: collects (row of the uint32 [C, P] view, pixel indices) of every store (clear_written).
    """
    shape, dtype, axis, c, p, groups, order, row_of = _raster_reading(header, channels, zero_others, expect_shape)
    if out is None:
        out = np.zeros(shape, dtype)  # (huge pages: a dense decode touches most of them; docs/BENCHMARKS.md)
    elif out.shape != shape or out.dtype != dtype or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(f"output buffer {out.dtype}{list(out.shape)} does not fit the stored {dtype}{list(shape)} "
                         "(C-contiguous, writable)")
    x = _channels_view(out.view(np.uint32), axis)
    store = Parts(parts, p, _budget(c, p), c)
    stores: list | None = None if written is None else []
    if written is not None:
        written.append((axis, stores))
    for g in groups:
        want = _wanted(g["rows"], order)
        if want is None or len(want):
            decode_group(GroupCodec.from_dict(g, store), store, x, want, row_of, stores)
    return out


def clear_written(out: np.ndarray, written: list) -> None:
    """Set back to +0.0 what decode_raster wrote into `out` (its `written` list): all of it is zero again."""
    for axis, stores in written:
        x = _channels_view(out.view(np.uint32), axis)
        for r, pix in stores:
            x[r][pix] = 0
    written.clear()


def pack_raster(header: dict, parts: list, channels: Sequence[int] | None = None, zero_others: bool = False,
                expect_shape: Sequence | None = None) -> PackedRaster:
    """The stored entries of a raster blob (only `channels`: renumbered in that order, or in place with
    `zero_others`) without a dense array."""
    shape, dtype, axis, c, p, groups, order, row_of = _raster_reading(header, channels, zero_others, expect_shape)
    out_c = shape[0] if axis == 0 else shape[-1] if axis == -1 else 1
    size = math.prod(shape)
    index_dtype = np.int32 if size < 1 << 31 else np.int64
    store = Parts(parts, p, _budget(c, p), c)
    found = []
    for g in groups:
        want = _wanted(g["rows"], order)
        if want is None or len(want):
            found.extend(group_rows(GroupCodec.from_dict(g, store), store, want))
    n = sum(len(pix) for _, pix, _ in found)
    index, vals = np.empty(n, index_dtype), np.empty(n, np.uint32)
    start = 0
    for r, pix, v in found:  # each row's entries straight into the two outputs, in the same order as ever
        r = r if row_of is None else int(row_of[r])
        stop = start + len(pix)
        if axis == -1:
            np.multiply(pix, out_c, out=index[start:stop], casting="unsafe")
            index[start:stop] += r
        else:
            np.add(pix, r * p, out=index[start:stop], casting="unsafe")
        vals[start:stop] = v
        start = stop
    return PackedRaster(shape, dtype, index, vals.view(dtype))


def encode_flow_fractions(flow: np.ndarray, cells: np.ndarray, den: np.ndarray, num: np.ndarray) -> bytes | None:
    """A flow [..., 2] whose entries at flat cells `cells` are float32(num / den) and +0.0 elsewhere, as a
    ``ratio`` group; None when that does not reproduce `flow` exactly (then encode_raster applies)."""
    if flow.dtype != np.float32 or flow.shape[-1:] != (2,) or num.shape != (2, len(cells)) or len(den) != len(cells):
        return None
    p = flow.size // 2
    if len(cells) and (den.min() < 1 or cells.min() < 0 or cells.max() >= p or np.any(np.diff(cells) <= 0)):
        return None
    if np.any(num != np.rint(num)):
        return None
    values = (num / den).astype(np.float32)
    x = flow.reshape(-1, 2)
    if not np.array_equal(values.T.view(np.uint32), x[cells].view(np.uint32)):
        return None
    if np.count_nonzero(x.view(np.uint32)) != np.count_nonzero(values.view(np.uint32)):
        return None  # a value off the listed cells
    mask = np.zeros(p, np.uint8)
    mask[cells] = 1
    den_dtype = smallest_uint(int(den.max()) if len(den) else 0)
    q = np.rint(num / den).astype(np.int64) if len(den) else np.zeros((2, 0), np.int64)
    r = num.astype(np.int64) - q * den
    span = lambda a: (int(a.min()), int(a.max())) if a.size else (0, 0)  # noqa: E731
    q_dtype, r_dtype = smallest_int(*span(q)), smallest_int(*span(r))
    parts = [compress(np.packbits(mask), 1), compress(shuffle_bytes(den.astype(den_dtype)), 6)]
    parts += [compress(shuffle_bytes(q[i].astype(q_dtype)), 6) for i in range(2)]
    parts += [compress(shuffle_bytes(r[i].astype(r_dtype)), 6) for i in range(2)]
    group = Ratio([0, 1], 0, len(cells), 1, den_dtype.itemsize, [2, 3], q_dtype.itemsize, [4, 5], r_dtype.itemsize)
    header = {"kind": "raster", "dtype": "<f4", "shape": list(flow.shape), "channel_axis": -1,
              "groups": [group.to_dict()]}
    return pack_blob(header, parts)


def encode_gt(key: str, value: np.ndarray, fractions=None) -> bytes:
    """One ground-truth array: flows as fractions when given and exact, else channel groups."""
    if key.endswith("_flow"):
        if fractions is not None:
            blob = encode_flow_fractions(value, *fractions)
            if blob is not None:
                return blob
        return encode_raster(value, channel_axis=-1)
    x = _channels_view(np.ascontiguousarray(value).view(np.uint32), 0 if value.ndim == 3 else None)
    parts: list[bytes] = []
    group = encode_dense_group(list(range(x.shape[0])), x, parts, ("zeros", "bits", "sparse"), first_fit=True)
    header = {"kind": "raster", "dtype": value.dtype.str, "shape": list(value.shape),
              "channel_axis": 0 if value.ndim == 3 else None, "groups": [group]}
    return pack_blob(header, parts)


# -- the sparse 3D input -----------------------------------------------------------------------------------------


def voxel_planes_blob(agents: np.ndarray, road: np.ndarray, t_n: int, h: int, w: int) -> bytes:
    """agents uint8 [3 * t_n, packed] (vehicle t.., pedestrian t.., cyclist t..), road uint8 [3, packed]."""
    header = {"kind": "voxel_planes", "t": t_n, "h": h, "w": w}
    return pack_blob(header, [compress(agents, 1), compress(road, 1)])  # (packed planes: level 1 is as small as 3)


def codes_to_planes(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """uint8 voxel codes [T, H * W] (road bits equal at every t) -> (agent planes, road planes) as voxel_planes."""
    t_n, p = codes.shape
    agents = np.stack([np.packbits((codes[t] >> c) & 1) for c in range(3) for t in range(t_n)])
    road = np.stack([np.packbits((codes[0] >> b) & 1) for b in ROAD_CODE_BITS])
    return agents, road


def encode_input_3d(coords: np.ndarray, feats: np.ndarray, size: int | None = None) -> bytes:
    """The SPEC 3D input: voxel planes when exact (0/1 features, sorted unique coords, road equal at every t), else
    the two tables byte-shuffled (`voxel_table`). `size`: the grid's H = W (default: from the coords)."""
    blob = _try_voxel_planes(coords, feats, size)
    if blob is not None:
        return blob
    header = {"kind": "voxel_table", "coords": [coords.dtype.str, list(coords.shape)],
              "feats": [feats.dtype.str, list(feats.shape)]}
    return pack_blob(header, [compress(shuffle_bytes(np.ascontiguousarray(coords)), 6),
                              compress(shuffle_bytes(np.ascontiguousarray(feats)), 6)])


def _try_voxel_planes(coords: np.ndarray, feats: np.ndarray, size: int | None) -> bytes | None:
    if coords.dtype != np.int32 or feats.dtype != np.float32 or coords.ndim != 2 or coords.shape[1:] != (3,):
        return None
    if feats.shape != (len(coords), NUM_FEATURES) or coords.size and coords.min() < 0:
        return None
    fb = feats.view(np.uint32)
    ones = fb == ONE_BITS
    if np.count_nonzero(ones) != np.count_nonzero(fb):
        return None
    top = coords.max(axis=0) + 1 if len(coords) else np.zeros(3, np.int64)
    # the SPEC grid (11 steps, H = W = size) when the caller knows it, else just what the coords span
    t_n = NUM_HISTORY_STEPS if size is not None else int(max(top[0], 1))
    h = w = int(size) if size is not None else int(max(top[1], top[2], 1))
    if top[0] > t_n or top[1] > h or top[2] > w:
        return None
    lin = coords[:, 1].astype(np.int64) * w + coords[:, 2]
    code = (ones.astype(np.uint8) << np.arange(NUM_FEATURES, dtype=np.uint8)).sum(axis=1, dtype=np.uint8)
    codes = np.zeros((t_n, h * w), np.uint8)
    codes[coords[:, 0], lin] = code & 0b000111
    road = np.zeros(h * w, np.uint8)
    road[lin] |= code & 0b111000
    codes |= road
    agents, road_planes = codes_to_planes(codes)
    blob = voxel_planes_blob(agents, road_planes, t_n, h, w)
    header, parts = unpack_blob(blob)
    c2, f2 = decode_voxels(header, parts)
    if not (np.array_equal(c2, coords) and np.array_equal(f2.view(np.uint32), fb)):
        return None  # unsorted, duplicated or all-zero voxels, or road that changes with t
    return blob


def _voxel_meta(header: dict, expect_shape: Sequence | None = None) -> tuple[int, int, int]:
    t_n, h, w = header.get("t"), header.get("h"), header.get("w")
    if not all(checks.is_int(v) and 0 < v <= 1 << 16 for v in (t_n, h, w)) or t_n * h * w > MAX_ELEMENTS:
        raise BlobError(f"voxel grid {t_n!r} x {h!r} x {w!r} is not a size")
    checks.check_shape((t_n, h, w), expect_shape, "voxel grid")
    return t_n, h, w


VOXEL_WINDOW_BYTES = 32 << 20  # temporaries of one window of pixels (its gathered bits of every plane)


def _voxel_windows(header: dict, parts: list, expect_shape: Sequence | None, dense_codes: np.ndarray | None = None
                   ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(codes uint8 [T, U] at the pixels with a voxel at some step, those pixels int64 [U] ascending) of each
    window of pixels in turn: a window's temporaries (the bits of its listed pixels in all 3T + 3 planes) stay
    under VOXEL_WINDOW_BYTES whatever the grid; a real scene is one window. With `dense_codes` (all-zero uint8
    [T, H * W]) a window where most pixels hold a voxel is written there plane by plane instead (no gather)."""
    t_n, h, w = _voxel_meta(header, expect_shape)
    p = h * w
    store = Parts(parts, p, part_budget(t_n * p))  # ((3T + 3) planes of P bits: well under 2 x T x P bytes)
    agents, road = store.packed(0, 3 * t_n), store.packed(1, 3)
    planes = 3 * t_n + 3
    window = max(64, VOXEL_WINDOW_BYTES // (planes + 17) // 512 * 64)  # packed bytes per window (8 px each)
    for b0 in range(0, agents.shape[1], window):
        a, r = agents[:, b0 : b0 + window], road[:, b0 : b0 + window]
        union = np.bitwise_or.reduce(a, axis=0) | np.bitwise_or.reduce(r, axis=0)
        n_px = min(p - 8 * b0, 8 * a.shape[1])
        if dense_codes is not None and 4 * int(np.bitwise_count(union).sum(dtype=np.int64)) > n_px:
            _dense_window(a, r, t_n, dense_codes[:, 8 * b0 : 8 * b0 + n_px])
            continue
        local = set_bits(union, n_px)
        byte, shift = local >> 3, (7 - (local & 7)).astype(np.uint8)
        # the bit of every listed pixel in every plane: one gather of their bytes, one shift ([3T + 3, U])
        bits = np.concatenate([a, r]).take(byte, axis=1)
        bits >>= shift
        bits &= 1
        codes = bits[:t_n]
        for j in range(1, 3):
            codes |= bits[j * t_n : (j + 1) * t_n] << j
        codes |= (bits[3 * t_n] << 3) | (bits[3 * t_n + 1] << 4) | (bits[3 * t_n + 2] << 5)
        yield codes, local + 8 * b0 if b0 else local


def _dense_window(agents: np.ndarray, road: np.ndarray, t_n: int, out: np.ndarray) -> None:
    """Codes of one window, every pixel, into out [T, n] (all zero): bit j of code[t] is agent plane j * T + t,
    bits 3-5 the road planes (the same at every t); the same codes as the gather, pixel for pixel."""
    n = out.shape[1]
    road_code = np.zeros(n, np.uint8)
    for k in range(3):
        road_code |= np.unpackbits(road[k], count=n) << np.uint8(3 + k)
    for t in range(t_n):
        row = out[t]
        row |= road_code
        for j in range(3):
            row |= np.unpackbits(agents[j * t_n + t], count=n) << np.uint8(j)


def _voxel_pixels(header: dict, parts: list, expect_shape: Sequence | None) -> tuple[np.ndarray, np.ndarray]:
    """(codes uint8 [T, U] at the pixels with a voxel at some step, those pixels int64 [U] ascending)."""
    got = list(_voxel_windows(header, parts, expect_shape))
    if len(got) == 1:
        return got[0]
    return np.concatenate([c for c, _ in got], axis=1), np.concatenate([x for _, x in got])


def voxel_codes(header: dict, parts: list, expect_shape: Sequence | None = None) -> np.ndarray:
    """uint8 [T, H, W] voxel codes (bit j = feature j) of a voxel_planes blob."""
    t_n, h, w = _voxel_meta(header, expect_shape)
    codes = np.zeros((t_n, h * w), np.uint8)
    for at, pixels in _voxel_windows(header, parts, expect_shape, dense_codes=codes):
        codes[:, pixels] = at
    return codes.reshape(t_n, h, w)


def decode_voxels(header: dict, parts: list, packed: bool = False, expect_shape: Sequence | None = None):
    """The SPEC pair (coords, feats) of a voxel_planes blob, or its PackedVoxels when `packed`."""
    t_n, h, w = _voxel_meta(header, expect_shape)
    at, pixels = _voxel_pixels(header, parts, expect_shape)
    if packed:
        return pack_voxel_codes(at, pixels, h, w)
    return voxels_from_codes(at, pixels, w)


def decode_voxel_table(header: dict, parts: list, expect_shape: Sequence | None = None) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """The two arrays of a voxel_table blob: coords [N, 3] and feats [N, 6], N at most the voxels of the grid
    `expect_shape` (checks.check_shape) allows."""
    limit = MAX_ELEMENTS // NUM_FEATURES if expect_shape is None else math.prod(checks.largest(expect_shape))
    specs = []
    for key, width in (("coords", 3), ("feats", NUM_FEATURES)):
        spec = header.get(key)
        if not isinstance(spec, list) or len(spec) != 2:
            raise BlobError(f"voxel table lacks a {key} dtype and shape")
        dtype = checks.dtype_of(spec[0], f"voxel table {key}", "iuf")
        shape = checks.shape_of(spec[1], f"voxel table {key}", MAX_ELEMENTS)
        if len(shape) != 2 or shape[1] != width or shape[0] > limit:
            raise BlobError(f"voxel table {key} {dtype}{list(shape)} is not [N <= {limit}, {width}]")
        specs.append((dtype, shape))
    if specs[0][1][0] != specs[1][1][0]:
        raise BlobError(f"voxel table has {specs[0][1][0]} coords and {specs[1][1][0]} feats")
    store = Parts(parts, 0, part_budget(sum(math.prod(s) * d.itemsize for d, s in specs)))
    out = [store.array(i, d, math.prod(s), shuffled=True).reshape(s).copy() for i, (d, s) in enumerate(specs)]
    return out[0], out[1]


# -- any other array ---------------------------------------------------------------------------------------------


def encode_raw(a: np.ndarray) -> bytes:
    """Any numeric array, its C-order bytes."""
    return pack_blob(
        {"kind": "raw", "dtype": a.dtype.str, "shape": list(a.shape)}, [compress(np.ascontiguousarray(a), 3)]
    )


def decode_raw(header: dict, parts: list, expect_shape: Sequence | None = None,
               max_bytes: int | None = None) -> np.ndarray:
    """The array of a raw blob (of a shape that fits `expect_shape`, and of at most `max_bytes` when given)."""
    dtype = checks.dtype_of(header.get("dtype"), "raw", RAW_KINDS)
    shape = checks.shape_of(header.get("shape"), "raw", MAX_ELEMENTS)
    checks.check_shape(shape, expect_shape, "array")
    n = math.prod(shape)
    if max_bytes is not None and n * dtype.itemsize > max_bytes:
        raise BlobError(f"raw blob {dtype}{list(shape)} is bigger than the {max_bytes} bytes allowed")
    return Parts(parts, 0, part_budget(n * dtype.itemsize)).array(0, dtype, n).reshape(shape).copy()


# -- one array key <-> one blob ----------------------------------------------------------------------------------


def encode_array(key: str, value: np.ndarray, size: int | None = None) -> bytes:
    """The blob of one array key of a SPEC sample (the 3D input: key INPUT_3D, value the (coords, feats) pair)."""
    if key == INPUT_3D:
        return encode_input_3d(*value, size=size)
    if key == "input_2d" and value.dtype == np.float32 and value.ndim == 3:
        return encode_raster(value, 0, INPUT_2D_GROUPS if value.shape[0] == len(ch.INPUT_2D_CHANNELS) else None)
    if key.startswith("gt_") and value.dtype == np.float32:
        return encode_gt(key, value)
    if value.dtype.hasobject:
        raise ValueError(f"sample key {key!r} is an object array; only numeric arrays can be stored")
    if value.dtype.itemsize == 4 and value.size:
        return encode_raster(value, channel_axis=-1 if key.endswith("_flow") and value.ndim >= 2 else None)
    return encode_raw(value)


def _raster_bytes(header: dict) -> int:
    shape = checks.shape_of(header.get("shape"), "raster", MAX_ELEMENTS)
    return 4 * math.prod(shape)


def decode_blob(key: str, blob: bytes | memoryview, plan: ReadPlan = ALL, out: np.ndarray | None = None,
                written: list | None = None) -> dict:
    """The sample keys of one array blob as `plan` reads them: {key: array} ({input_3d_coords, input_3d_feats} for
    the 3D input, or {input_3d: PackedVoxels} when packed); raster keys come as PackedRaster when packed, input_2d
    with the plan's channels.

    The stored array must fit the plan's expectation for `key` (what the caller's metadata says; default:
    budget.expected_shape, the schema's envelope), a schema key must be of its kind and dtype, and any other key of
    at most budget.MAX_OTHER_BYTES when nothing sizes it. `out` (an all-zero array to decode a raster into) and
    `written` are decode_raster's. Every failure is a BlobError, whatever the bytes.
    """
    packed = plan.packed and (key == INPUT_3D or is_raster_key(key))
    channels, zero_others = plan.channels_of(key), plan.zero_others
    with blob_errors(f"{key} blob"):
        header, parts = unpack_blob(blob)
        kind = header["kind"]
        expect = expected_shape(key, plan.expect)
        _check_kind(key, kind, header)
        if kind == "raster":
            if expect is None and _raster_bytes(header) > MAX_OTHER_BYTES:
                raise BlobError(f"raster of shape {header.get('shape')} is bigger than the {MAX_OTHER_BYTES} bytes "
                                f"allowed for {key!r}")
            if packed:
                return {key: pack_raster(header, parts, channels, zero_others, expect)}
            return {key: decode_raster(header, parts, out, channels, expect, zero_others, written)}
        if kind == "voxel_planes":
            if packed:
                return {INPUT_3D: decode_voxels(header, parts, True, expect)}
            return dict(zip(INPUT_3D_KEYS, decode_voxels(header, parts, False, expect)))
        if kind == "voxel_table":
            return dict(zip(INPUT_3D_KEYS, decode_voxel_table(header, parts, expect)))
        return {key: decode_raw(header, parts, expect, MAX_OTHER_BYTES if expect is None else None)}


_KINDS = {"raster", "voxel_planes", "voxel_table", "raw"}


def _check_kind(key: str, kind: str, header: dict) -> None:
    """BlobError unless a blob of `kind` may hold `key` (and a schema raster is float32)."""
    if kind not in _KINDS:
        raise BlobError(f"unknown blob kind {kind[:80]!r}")
    if key == INPUT_3D:
        allowed = ("voxel_planes", "voxel_table")
    elif is_schema_raster(key):
        allowed = ("raster",)
        if kind == "raster" and header.get("dtype") != RASTER_KEYS_DTYPE:
            raise BlobError(f"{key} is stored as {str(header.get('dtype'))[:40]!r}, not float32 ({RASTER_KEYS_DTYPE})")
    elif key in ("scenario_id", "sdc_pose"):
        allowed = ()
    else:
        allowed = ("raster", "raw")
    if kind not in allowed:
        raise BlobError(f"{key} cannot be a {kind!r} blob" + (f" (only {', '.join(allowed)})" if allowed else ""))


def member_keys(member: str) -> tuple[str, ...]:
    """The sample keys a member (e.g. 'input_2d.ofb') decodes to."""
    key = member.split(".", 1)[0]
    return INPUT_3D_KEYS if key == INPUT_3D else (key,)


def members_for(member_names: Iterable[str], columns: Iterable[str] | None) -> list[str]:
    """The members needed to decode `columns` (all when None); ValueError naming unknown columns."""
    names = list(member_names)
    if columns is None:
        return names
    wanted = set(columns)
    if INPUT_3D in wanted:
        wanted |= set(INPUT_3D_KEYS)
    chosen = [m for m in names if wanted & set(member_keys(m))]
    known = {k for m in names for k in member_keys(m)}
    unknown = wanted - known - {INPUT_3D}
    if unknown:
        raise ValueError(f"unknown columns {sorted(unknown)}; this dataset has {sorted(known)}")
    return chosen
