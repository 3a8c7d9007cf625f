"""Lossless codecs for groups of raster channels, on the raw 32-bit patterns (docs/ENCODING.md, "raster").

A raster is viewed as uint32 [C, P] (C channels of P pixels). A group covers some channels ("rows") and names
the blob parts it reads; parts may be shared by groups (the occupancy planes tell the attribute groups where
agents are). Every codec reproduces the bit patterns exactly (-0.0, NaN payloads and denormals survive):

- ``zeros``:   every value is +0.0.
- ``bits``:    every value is +0.0 or 1.0; plane `planes[i]` of a part of packed bit planes [N, P] is row i.
- ``palette``: a part with an id per pixel (0 = all zero) and a part with the table [C, K] of non-zero tuples.
- ``sparse``:  a part with the P-bit mask of pixels with a non-zero tuple and a part with their values [C, n].
- ``ids``:     the union of some bit planes gives the pixels, a part holds one id per such pixel (raster order,
               from `offset`, `count` of them), a table part [tn, K] the values: row i is table[trows[i]][id].
- ``idmap``:   a part with an id per pixel and a table part as for ``ids``.
- ``ratio``:   float32 values that are float32(num / den) of integers: a P-bit mask, per masked pixel a den and,
               per row, num as q * den + r with q = round(num / den) (what the ground truth flow is: a mean of
               integer displacements; q is the rounded flow, smooth over an agent, r the small remainder).

Tables, values and wide ids are byte-shuffled; every part is a zstd frame whose size the reader knows before
decompressing (blob.decompress).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .blob import BlobError, compress, decompress, shuffle_bytes, unshuffle_bytes

ONE_BITS = np.float32(1.0).view(np.uint32)
MAX_PALETTE = 65535
_ID_DTYPES = {1: np.dtype("u1"), 2: np.dtype("<u2"), 4: np.dtype("<u4")}
_NUM_DTYPES = {1: np.dtype("i1"), 2: np.dtype("<i2"), 4: np.dtype("<i4")}


def packed_bytes(p: int) -> int:
    """Bytes of one packed bit plane of p pixels."""
    return (p + 7) // 8


def smallest_uint(max_value: int) -> np.dtype:
    """uint8/16/32 that holds max_value."""
    return _ID_DTYPES[1 if max_value < 1 << 8 else 2 if max_value < 1 << 16 else 4]


def smallest_int(lo: int, hi: int) -> np.dtype:
    """int8/16/32 that holds [lo, hi]."""
    for dt in _NUM_DTYPES.values():
        if np.iinfo(dt).min <= lo and hi <= np.iinfo(dt).max:
            return dt
    raise ValueError(f"integers in [{lo}, {hi}] do not fit int32")


class Parts:
    """The parts of one blob, decompressed on first use and cached (groups share parts)."""

    def __init__(self, parts: list, p: int, budget: int = 1 << 31):
        self._parts = parts
        self.p = p
        self._budget = budget  # bytes all parts may inflate to together (hostile headers)
        self._raw: dict[int, bytes] = {}
        self._arrays: dict[tuple, np.ndarray] = {}
        self._planes: dict[int, np.ndarray] = {}
        self._unions: dict[tuple, np.ndarray] = {}

    def raw(self, i: int, expected: int) -> bytes:
        if not isinstance(i, int) or not 0 <= i < len(self._parts):
            raise BlobError(f"group refers to part {i!r}; the blob has {len(self._parts)}")
        got = self._raw.get(i)
        if got is None:
            if expected > self._budget:
                raise BlobError(f"part {i} would inflate to {expected} bytes, beyond what the array can need")
            self._budget -= expected
            got = self._raw[i] = decompress(self._parts[i], expected, f"part {i}")
        elif len(got) != expected:
            raise BlobError(f"part {i} is read as {expected} bytes and as {len(got)}")
        return got

    def array(self, i: int, dtype: np.dtype, count: int, shuffled: bool = False) -> np.ndarray:
        """A part as `count` items of `dtype` (read-only; cached: groups share parts)."""
        dtype = np.dtype(dtype)
        key = (i, dtype.str, count, shuffled)
        got = self._arrays.get(key)
        if got is None:
            b = self.raw(i, dtype.itemsize * count)
            got = (
                unshuffle_bytes(b, dtype, count) if shuffled and dtype.itemsize > 1 else np.frombuffer(b, dtype, count)
            )
            self._arrays[key] = got
        return got

    def packed(self, i: int, nplanes: int) -> np.ndarray:
        """uint8 [nplanes, ceil(P / 8)] of a part of packed bit planes."""
        got = self._planes.get(i)
        if got is None or got.shape[0] != nplanes:
            got = np.frombuffer(self.raw(i, nplanes * packed_bytes(self.p)), np.uint8).reshape(nplanes, -1)
            self._planes[i] = got
        return got

    def plane_pixels(self, i: int, nplanes: int, plane: int) -> np.ndarray:
        """Pixel indices (ascending) set in one plane of part i."""
        return self.union(i, nplanes, [plane])

    def union(self, i: int, nplanes: int, planes: list[int]) -> np.ndarray:
        """Pixel indices (ascending) set in any of `planes` of part i."""
        key = (i, tuple(planes))
        got = self._unions.get(key)
        if got is None:
            packed = self.packed(i, nplanes)
            _check_indices(planes, nplanes, "plane")
            row = packed[planes[0]] if len(planes) == 1 else np.bitwise_or.reduce(packed[planes], axis=0)
            got = self._unions[key] = set_bits(row, self.p)
        return got


def set_bits(packed: np.ndarray, p: int) -> np.ndarray:
    """Indices (ascending, int64) of the set bits among the first p of a packbits-ordered uint8 array."""
    n = len(packed)
    if n >= 64 and n % 8 == 0:  # scan 8 bytes at a time, unpack only the non-zero words (set pixels cluster)
        words = np.frombuffer(packed, np.uint64) if packed.flags.c_contiguous else packed.copy().view(np.uint64)
        nz = np.flatnonzero(words)
        if len(nz) * 4 > len(words):  # dense: unpack it all (a bool scan is fast)
            return np.flatnonzero(np.unpackbits(packed, count=p).view(bool))
        idx = np.flatnonzero(np.unpackbits(packed.reshape(-1, 8)[nz], axis=1).view(bool))
        pix = nz[idx >> 6] * 64 + (idx & 63)
    elif np.count_nonzero(packed) * 16 > n:
        return np.flatnonzero(np.unpackbits(packed, count=p).view(bool))
    else:  # sparse: unpack only its non-zero bytes
        nz = np.flatnonzero(packed)
        idx = np.flatnonzero(np.unpackbits(packed[nz]).view(bool))
        pix = nz[idx >> 3] * 8 + (idx & 7)
    return pix[pix < p] if len(pix) and pix[-1] >= p else pix


def _check_indices(values, bound: int, what: str) -> None:
    if not all(isinstance(v, int) and 0 <= v < bound for v in values):
        raise BlobError(f"{what} indices {values} outside [0, {bound})")


def _positive(desc: dict, key: str, limit: int = 1 << 40) -> int:
    v = desc.get(key)
    if not isinstance(v, int) or not 0 <= v <= limit:
        raise BlobError(f"group field {key!r} = {v!r} is not a count")
    return v


# -- encoders of dense groups ------------------------------------------------------------------------------------


def _nonzero_pixels(x: np.ndarray) -> np.ndarray:
    # nonzero() over bools is several times faster than over integers
    return np.flatnonzero(x.any(axis=0)) if x.shape[0] > 1 else np.flatnonzero(x[0] != 0)


def encode_dense_group(x: np.ndarray, parts: list[bytes], codecs=("zeros", "bits", "palette", "sparse"),
                       first_fit: bool = False) -> dict:
    """Encode a uint32 [C, P] group with the smallest applicable codec of `codecs` (with `first_fit`, the first
    applicable one: faster), appending its parts to `parts`.

    Returns:
        The group description without "rows" (codec name, part indices, parameters).
    """
    assert x.dtype == np.uint32 and x.ndim == 2, (x.dtype, x.shape)
    c, p = x.shape
    pix = _nonzero_pixels(x)
    if len(pix) == 0 and "zeros" in codecs:
        return {"codec": "zeros"}
    options: list[tuple[dict, list[bytes]]] = []
    if "bits" in codecs:
        ones = x == ONE_BITS
        if np.count_nonzero(ones) == np.count_nonzero(x):
            options.append(({"codec": "bits", "planes": list(range(c)), "nplanes": c},
                            [compress(np.packbits(ones, axis=1), 1)]))
    if "palette" in codecs and len(pix) and not (first_fit and options):
        tuples = np.ascontiguousarray(x[:, pix].T)  # [n, C]
        uniq, inverse = np.unique(tuples.view(np.dtype((np.void, 4 * c))).reshape(-1), return_inverse=True)
        k = len(uniq)
        if k <= MAX_PALETTE:
            id_dtype = smallest_uint(k)
            ids = np.zeros(p, id_dtype)
            ids[pix] = inverse.reshape(-1) + 1
            table = np.frombuffer(uniq.tobytes(), "<u4").reshape(k, c).T  # [C, K]
            options.append(({"codec": "palette", "k": k, "id_bytes": id_dtype.itemsize},
                            [compress(shuffle_bytes(ids) if id_dtype.itemsize > 1 else ids, 6),
                             compress(shuffle_bytes(table), 6)]))
    if ("sparse" in codecs and not (first_fit and options)) or not options:
        mask = np.zeros(p, bool)
        mask[pix] = True
        options.append(({"codec": "sparse", "n": int(len(pix))},
                        [compress(np.packbits(mask), 1), compress(shuffle_bytes(x[:, pix]), 6)]))
    desc, own = min(options, key=lambda o: sum(map(len, o[1])))
    first = len(parts)
    parts.extend(own)
    refs = {"bits": ("part",), "palette": ("ids", "table"), "sparse": ("mask", "values")}[desc["codec"]]
    return {**desc, **{name: first + j for j, name in enumerate(refs)}}


# -- the one parser ----------------------------------------------------------------------------------------------


def group_rows(desc: dict, parts: Parts, rows: list[int],
               zeros_ok: bool = False) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The decoded group row by row: (row, ascending pixel indices, uint32 values there); all other pixels +0.0.

    Values may be one uint32 scalar for all pixels (``bits``). Only the rows in `rows` (a subset of the group's)
    are decoded. With `zeros_ok` the listed values may include +0.0 (what a scatter into zeros can take: it
    saves filtering them out). The one place that parses the codecs: dense decoding scatters these, packing
    keeps them.
    """
    codec = desc.get("codec")
    group = desc["rows"]
    p = parts.p
    want = [i for i, r in enumerate(group) if r in rows]
    if codec == "zeros" or not want:
        return
    if codec == "bits":
        n = _positive(desc, "nplanes", 1 << 20)
        planes = desc["planes"]
        _check_indices(planes, n, "plane")
        for i in want:
            yield group[i], parts.plane_pixels(desc["part"], n, planes[i]), ONE_BITS
        return
    if codec in ("ids", "idmap", "palette"):
        id_dtype = _ID_DTYPES.get(desc.get("id_bytes"))
        if id_dtype is None:
            raise BlobError(f"id_bytes {desc.get('id_bytes')!r} is not 1, 2 or 4")
        if codec == "palette":
            k = _positive(desc, "k", MAX_PALETTE)
            table = parts.array(desc["table"], np.uint32, len(group) * k, shuffled=True).reshape(len(group), k)
            table = np.concatenate([np.zeros((len(group), 1), np.uint32), table], axis=1)
            trows, ids_part, k = list(range(len(group))), desc["ids"], k + 1
            lut_nonzero = table != 0
        else:
            k, tn = _positive(desc, "k", 1 << 31), _positive(desc, "tn", 1 << 20)
            trows = desc["trows"]
            _check_indices(trows, tn, "table row")
            if len(trows) != len(group):
                raise BlobError("ids group has a table row per channel")
            table = parts.array(desc["table"], np.uint32, tn * k, shuffled=True).reshape(tn, k)
            if desc.get("table_delta"):  # entries stored as differences of successive bit patterns (mod 2**32)
                table = np.cumsum(table, axis=1, dtype=np.uint32)
            lut_nonzero = table != 0
            ids_part = desc["ids"]
        if codec == "ids":
            pix = parts.union(desc["mask"], _positive(desc, "nplanes", 1 << 20), desc["planes"])
            offset, count = _positive(desc, "offset"), _positive(desc, "count")
            if count != len(pix):
                raise BlobError(f"ids group has {count} ids for {len(pix)} pixels")
            total = _positive(desc, "total")
            if offset + count > total:
                raise BlobError(f"ids [{offset}, {offset + count}) outside the {total} stored")
            ids = parts.array(ids_part, id_dtype, total, shuffled=True)
            if desc.get("ids_delta"):  # stored as differences of successive ids (mod 2**bits)
                ids = np.cumsum(ids, dtype=id_dtype)
            ids = ids[offset : offset + count]
        else:
            ids = parts.array(ids_part, id_dtype, p, shuffled=True)
            pix = np.flatnonzero(ids != 0)  # (a scan of bools is several times faster than one of ints)
            ids = ids[pix]
        sel = ids.astype(np.intp)  # (fancy indexing is fastest with intp indices)
        if sel.size and int(sel.max()) >= k:
            raise BlobError(f"id {int(sel.max())} beyond the table's {k} entries")
        used = None
        for i in want:
            lut = table[trows[i]]
            nonzero = lut_nonzero[trows[i]]
            count = np.count_nonzero(nonzero)
            if count == 0:
                continue
            if not zeros_ok and used is None:  # the ids these pixels use: a +0.0 elsewhere in a table costs nothing
                used = np.zeros(k, bool)
                used[sel] = True
            if zeros_ok or not np.any(used & ~nonzero):
                yield group[i], pix, lut[sel]
            else:  # only the non-zero values: fewer scattered stores and untouched zero pages
                keep = np.flatnonzero(nonzero[sel])
                yield group[i], pix[keep], lut[sel[keep]]
        return
    if codec == "sparse":
        n = _positive(desc, "n", p)
        pix = parts.plane_pixels(desc["mask"], 1, 0)
        if len(pix) != n:
            raise BlobError(f"sparse group mask has {len(pix)} pixels set, its header says {n}")
        values = parts.array(desc["values"], np.uint32, len(group) * n, shuffled=True).reshape(len(group), n)
        for i in want:
            yield group[i], pix, values[i]
        return
    if codec == "ratio":
        n = _positive(desc, "n", p)
        pix = parts.plane_pixels(desc["mask"], 1, 0)
        if len(pix) != n:
            raise BlobError(f"ratio group mask has {len(pix)} pixels set, its header says {n}")
        den_dtype = _ID_DTYPES.get(desc.get("den_bytes"))
        q_dtype, r_dtype = _NUM_DTYPES.get(desc.get("q_bytes")), _NUM_DTYPES.get(desc.get("r_bytes"))
        q_parts, r_parts = desc.get("q", ()), desc.get("r", ())
        if den_dtype is None or q_dtype is None or r_dtype is None or not len(q_parts) == len(r_parts) == len(group):
            raise BlobError("ratio group needs den_bytes, q_bytes, r_bytes and q and r parts per channel")
        den_int = parts.array(desc["den"], den_dtype, n, shuffled=True).astype(np.int64)
        den = den_int.astype(np.float64)
        for i in want:
            q = parts.array(q_parts[i], q_dtype, n, shuffled=True).astype(np.int64)
            num = (q * den_int + parts.array(r_parts[i], r_dtype, n, shuffled=True)).astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                values = (num / den).astype(np.float32).view(np.uint32)
            if zeros_ok:
                yield group[i], pix, values
                continue
            keep = np.flatnonzero(values != 0)
            yield group[i], pix[keep], values[keep]
        return
    raise BlobError(f"unknown channel codec {codec!r}")


def decode_group(desc: dict, parts: Parts, out: np.ndarray, rows: list[int], row_of: dict[int, int] | None = None,
                 written: list | None = None) -> None:
    """Write the `rows` of a group into `out`, a uint32 [R, P] array that is all zero there (row r goes to
    out[row_of[r]] when `row_of` is given, else to out[r]); `written` collects (output row, pixels) of every
    store, what a reused buffer must clear."""
    for r, pix, values in group_rows(desc, parts, rows, zeros_ok=True):
        r = r if row_of is None else row_of[r]
        if written is not None:
            written.append((r, pix))
        out[r][pix] = values
