"""Lossless codecs for groups of raster channels, on the raw 32-bit patterns (docs/ENCODING.md, "raster").

A raster is viewed as uint32 [C, P] (C channels of P pixels). A group covers some channels ("rows") and names
the blob parts it reads (each codec is a frozen dataclass in the registry CODECS, from_dict / to_dict for its
header entry); parts may be shared by groups (the occupancy planes tell the attribute groups where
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

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from . import checks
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
    """The parts of one raster blob (C channels of P pixels), decompressed on first use and cached (groups share
    parts), within a byte budget: what the parts inflate to and the tables derived from them, together, may not
    exceed `budget` (budget.part_budget of the array), so no header can make a decode hold more than that."""

    def __init__(self, parts: list, p: int, budget: int, c: int = 1):
        self._parts = parts
        self.p = p
        self.c = c  # channels of the raster: no plane, table or group count of one of its headers exceeds it
        self._budget = budget
        self._raw: dict[int, bytes] = {}
        self._sizes: dict[int, int] = {}
        self._arrays: dict[tuple, np.ndarray] = {}
        self._planes: dict[int, np.ndarray] = {}
        self._derived: dict[tuple, object] = {}

    @property
    def count(self) -> int:
        """Parts of the blob."""
        return len(self._parts)

    def ref(self, desc: dict, key: str) -> int:
        """The part a group field names (BlobError unless the blob has it)."""
        return checks.part_index(desc, key, len(self._parts))

    def charge(self, nbytes: int, what: str) -> None:
        """Count `nbytes` against the budget (BlobError, before anything is allocated, if they do not fit)."""
        if nbytes > self._budget:
            raise BlobError(f"{what} would need {nbytes} bytes, more than its array can need")
        self._budget -= nbytes

    def raw(self, i: int, expected: int) -> bytes:
        """The bytes of part i, which must inflate to `expected` bytes (each time it is read)."""
        if not checks.is_int(i) or not 0 <= i < len(self._parts):
            raise BlobError(f"group refers to part {i!r}; the blob has {len(self._parts)}")
        known = self._sizes.setdefault(i, expected)
        if known != expected:
            raise BlobError(f"part {i} is read as {expected} bytes and as {known}")
        got = self._raw.get(i)
        if got is None:
            self.charge(expected, f"part {i}")
            got = self._raw[i] = decompress(self._parts[i], expected, f"part {i}")
        return got

    def array(self, i: int, dtype: np.dtype, count: int, shuffled: bool = False) -> np.ndarray:
        """A part as `count` items of `dtype` (read-only; cached: groups share parts)."""
        dtype = np.dtype(dtype)
        key = (i, dtype.str, count, shuffled)
        got = self._arrays.get(key)
        if got is None:
            b = self.raw(i, dtype.itemsize * count)
            if shuffled and dtype.itemsize > 1:
                got = unshuffle_bytes(b, dtype, count)
                del self._raw[i]  # the unshuffled copy replaces the bytes (a later raw read inflates, and pays, anew)
            else:
                got = np.frombuffer(b, dtype, count)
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
        return set_bits(self.packed(i, nplanes)[plane], self.p)

    def union(self, i: int, nplanes: int, planes: list[int]) -> np.ndarray:
        """Pixel indices (ascending) set in any of `planes` (distinct, in [0, nplanes)) of part i."""
        packed = self.packed(i, nplanes)
        row = packed[planes[0]] if len(planes) == 1 else np.bitwise_or.reduce(packed[planes], axis=0)
        return set_bits(row, self.p)

    def derived(self, key: tuple, nbytes: int, what: str, make):
        """make(), cached under `key` and charged `nbytes` once: what several groups derive from one part (a
        cumulated id stream, a table and its non-zero entries) is made once per blob, never once per group."""
        got = self._derived.get(key)
        if got is None:
            self.charge(nbytes, what)
            got = self._derived[key] = make()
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


# -- encoders of dense groups ------------------------------------------------------------------------------------


def _nonzero_pixels(x: np.ndarray) -> np.ndarray:
    # nonzero() over bools is several times faster than over integers
    return np.flatnonzero(x.any(axis=0)) if x.shape[0] > 1 else np.flatnonzero(x[0] != 0)


def encode_dense_group(rows: list[int], x: np.ndarray, parts: list[bytes],
                       codecs=("zeros", "bits", "palette", "sparse"), first_fit: bool = False) -> dict:
    """Encode a uint32 [C, P] group of raster rows `rows` with the smallest applicable codec of `codecs` (with
    `first_fit`, the first applicable one: faster), appending its parts to `parts`.

    Returns:
        The group's header entry (GroupCodec.to_dict).
    """
    assert x.dtype == np.uint32 and x.ndim == 2, (x.dtype, x.shape)
    c, p = x.shape
    pix = _nonzero_pixels(x)
    if len(pix) == 0 and "zeros" in codecs:
        return Zeros(rows).to_dict()
    options: list[tuple[Callable[[int], dict], list[bytes]]] = []  # (the entry given its first part, parts)
    if "bits" in codecs:
        ones = x == ONE_BITS
        if np.count_nonzero(ones) == np.count_nonzero(x):
            # (this writer has always put the part last; the compact encoders write Bits' own field order)
            options.append((lambda first: _reordered(Bits(rows, first, list(range(c)), c).to_dict(),
                                                     ("rows", "codec", "planes", "nplanes", "part")),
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
            options.append((lambda first: Palette(rows, k, id_dtype.itemsize, first, first + 1).to_dict(),
                            [compress(shuffle_bytes(ids) if id_dtype.itemsize > 1 else ids, 6),
                             compress(shuffle_bytes(table), 6)]))
    if ("sparse" in codecs and not (first_fit and options)) or not options:
        mask = np.zeros(p, bool)
        mask[pix] = True
        options.append((lambda first: Sparse(rows, int(len(pix)), first, first + 1).to_dict(),
                        [compress(np.packbits(mask), 1), compress(shuffle_bytes(x[:, pix]), 6)]))
    entry, own = min(options, key=lambda o: sum(map(len, o[1])))
    first = len(parts)
    parts.extend(own)
    return entry(first)


def _reordered(entry: dict, order: tuple[str, ...]) -> dict:
    return {k: entry[k] for k in order}


# -- the group codecs --------------------------------------------------------------------------------------------
#
# One frozen dataclass per codec, in one registry (CODECS), as zarr-python's codecs are: from_dict checks every
# field of a group's header entry against its raster before it is used (checks.py: part references exist, counts
# are bounded by what they count — pixels by P, planes and table rows by the raster's C channels, everything
# inflated by the budget of Parts — and index lists lie inside what they index and, where a repeat has no use,
# are distinct); to_dict gives the entry back, its fields in the order the encoders write them; read yields the
# decoded rows. check_groups has already made every group's rows distinct channels, each in one group only, so a
# decode does each stored row's work once: the work and the memory of a decode are O(header) in Python plus
# numpy work bounded by the inflated parts and rows x P. A group whose rows a read does not want is never parsed.

CODECS: dict[str, type[GroupCodec]] = {}


def register(cls: type[GroupCodec]) -> type[GroupCodec]:
    """Add a codec class to CODECS under its `name`."""
    CODECS[cls.name] = cls
    return cls


@dataclass(frozen=True)
class GroupCodec:
    """A group of raster rows (channels) and how they are stored; subclasses add the fields of their codec."""

    name: ClassVar[str]
    rows: list[int]

    @classmethod
    def from_dict(cls, data: Mapping, raster: Parts) -> GroupCodec:
        """The codec of a checked header entry (`rows` checked by check_groups) of a raster whose parts are
        `raster` (BlobError naming the field that does not fit)."""
        return CODECS[data["codec"]].parse(data, raster)

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> GroupCodec:
        return cls(data["rows"])

    def to_dict(self) -> dict:
        """The header entry: rows, codec and the codec's fields (flags only when set)."""
        out = {"rows": self.rows, "codec": self.name}
        for f in fields(self)[1:]:
            value = getattr(self, f.name)
            if not (f.default is False and value is False):
                out[f.name] = value
        return out

    def read(self, parts: Parts, want: Sequence[int], zeros_ok: bool) -> Iterator[tuple[int, np.ndarray, object]]:
        """(row, ascending pixel indices, uint32 values there) of the rows at positions `want`; see group_rows."""
        return iter(())


@register
@dataclass(frozen=True)
class Zeros(GroupCodec):
    """Every value is +0.0."""

    name: ClassVar[str] = "zeros"


@register
@dataclass(frozen=True)
class Bits(GroupCodec):
    """Every value is +0.0 or 1.0; plane `planes[i]` of `part` (packed bit planes [nplanes, P]) is row i."""

    name: ClassVar[str] = "bits"
    part: int = 0
    planes: list[int] = field(default_factory=list)
    nplanes: int = 0

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> Bits:
        n = checks.count(data, "nplanes", raster.c, "bits group")
        planes = checks.index_list(data.get("planes"), n, "plane", length=len(data["rows"]))
        return cls(data["rows"], raster.ref(data, "part"), planes, n)

    def read(self, parts, want, zeros_ok):
        packed = parts.packed(self.part, self.nplanes)
        for i in want:
            yield self.rows[i], set_bits(packed[self.planes[i]], parts.p), ONE_BITS


def _table(parts: Parts, i: int, tn: int, k: int, delta: bool) -> tuple[np.ndarray, np.ndarray]:
    """(uint32 table [tn, k] of part i, whether each table row holds a non-zero entry) of an ids or idmap group."""
    raw = parts.array(i, np.uint32, tn * k, shuffled=True).reshape(tn, k)
    table = raw
    if delta:  # entries stored as differences of successive bit patterns (mod 2**32)
        table = parts.derived(("table", i, tn, k), 4 * tn * k, f"part {i} cumulated",
                              lambda: np.cumsum(raw, axis=1, dtype=np.uint32))
    row_nonzero = parts.derived(("table_rows", i, tn, k, delta), tn * k, f"part {i} scanned",
                                lambda: np.any(table != 0, axis=1))
    return table, row_nonzero


def _table_fields(data: Mapping, raster: Parts) -> tuple[int, int, list[int], bool]:
    """(tn, k, trows, table_delta) of an ids or idmap group, checked (and its id_bytes)."""
    checks.choice(data, "id_bytes", _ID_DTYPES)
    tn, k = checks.count(data, "tn", raster.c, "ids group"), checks.count(data, "k", 1 << 31, "ids group")
    trows = checks.index_list(data.get("trows"), tn, "table row", length=len(data["rows"]))
    return tn, k, trows, checks.flag(data, "table_delta")


def _id_rows(rows: list[int], want, pix: np.ndarray, ids: np.ndarray, table: np.ndarray, row_nonzero: np.ndarray,
             trows, k: int, zeros_ok: bool, first: int = 0):
    """The rows of a group that stores an id per listed pixel and a table of values per id (id `first` + j is
    table column j)."""
    sel = ids.astype(np.intp)  # (fancy indexing is fastest with intp indices)
    if first:
        sel -= first
    if sel.size and int(sel.max()) >= k:
        raise BlobError(f"id {int(sel.max())} beyond the table's {k} entries")
    for i in want:
        t = trows[i]
        if not row_nonzero[t]:
            continue
        values = table[t][sel]
        if zeros_ok:
            yield rows[i], pix, values
            continue
        keep = np.flatnonzero(values)
        if len(keep) == len(values):
            yield rows[i], pix, values
        else:  # only the non-zero values: fewer scattered stores and untouched zero pages
            yield rows[i], pix[keep], values[keep]


@register
@dataclass(frozen=True)
class Palette(GroupCodec):
    """A part with an id per pixel (0 = all zero) and a part with the table [C, K] of non-zero tuples (id i > 0 is
    column i - 1)."""

    name: ClassVar[str] = "palette"
    k: int = 0
    id_bytes: int = 1
    ids: int = 0
    table: int = 0

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> Palette:
        checks.choice(data, "id_bytes", _ID_DTYPES)
        k = checks.count(data, "k", MAX_PALETTE, "palette group")
        return cls(data["rows"], k, data["id_bytes"], raster.ref(data, "ids"), raster.ref(data, "table"))

    def read(self, parts, want, zeros_ok):
        table = parts.array(self.table, np.uint32, len(self.rows) * self.k, shuffled=True).reshape(len(self.rows),
                                                                                                 self.k)
        row_nonzero = np.any(table != 0, axis=1)
        ids = parts.array(self.ids, _ID_DTYPES[self.id_bytes], parts.p, shuffled=True)
        pix = np.flatnonzero(ids != 0)  # (a scan of bools is several times faster than one of ints)
        return _id_rows(self.rows, want, pix, ids[pix], table, row_nonzero, range(len(self.rows)), self.k, zeros_ok,
                        first=1)


@register
@dataclass(frozen=True)
class IdMap(GroupCodec):
    """A part with an id per pixel (0 = none) and a table part [tn, K] of values: row i is table[trows[i]][id]."""

    name: ClassVar[str] = "idmap"
    ids: int = 0
    id_bytes: int = 1
    table: int = 0
    k: int = 0
    tn: int = 0
    trows: list[int] = field(default_factory=list)
    table_delta: bool = False

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> IdMap:
        tn, k, trows, delta = _table_fields(data, raster)
        return cls(data["rows"], raster.ref(data, "ids"), data["id_bytes"], raster.ref(data, "table"), k, tn, trows,
                   delta)

    def read(self, parts, want, zeros_ok):
        table, row_nonzero = _table(parts, self.table, self.tn, self.k, self.table_delta)
        ids = parts.array(self.ids, _ID_DTYPES[self.id_bytes], parts.p, shuffled=True)
        pix = np.flatnonzero(ids != 0)
        return _id_rows(self.rows, want, pix, ids[pix], table, row_nonzero, self.trows, self.k, zeros_ok)


@register
@dataclass(frozen=True)
class Ids(GroupCodec):
    """The union of `planes` of the bit-plane part `mask` gives the pixels; part `ids` holds one id per such pixel
    (raster order, from `offset`, `count` of them, of a stream of `total`), a table part [tn, K] the values: row i
    is table[trows[i]][id]. Ids and table may be stored as differences of successive values (the deltas)."""

    name: ClassVar[str] = "ids"
    mask: int = 0
    nplanes: int = 0
    planes: list[int] = field(default_factory=list)
    ids: int = 0
    offset: int = 0
    count: int = 0
    total: int = 0
    id_bytes: int = 1
    table: int = 0
    k: int = 0
    tn: int = 0
    trows: list[int] = field(default_factory=list)
    table_delta: bool = False
    ids_delta: bool = False

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> Ids:
        tn, k, trows, table_delta = _table_fields(data, raster)
        table, ids = raster.ref(data, "table"), raster.ref(data, "ids")
        nplanes = checks.count(data, "nplanes", raster.c, "ids group")
        planes = checks.index_list(data.get("planes"), nplanes, "mask plane", unique=True, nonempty=True)
        mask = raster.ref(data, "mask")
        n = checks.count(data, "count", raster.p, "ids group")
        total = checks.count(data, "total", 1 << 40, "ids group")
        offset = checks.count(data, "offset", total, "ids group")
        if offset + n > total:
            raise BlobError(f"ids [{offset}, {offset + n}) outside the {total} stored")
        return cls(data["rows"], mask, nplanes, planes, ids, offset, n, total, data["id_bytes"], table, k, tn, trows,
                   table_delta, checks.flag(data, "ids_delta"))

    def read(self, parts, want, zeros_ok):
        table, row_nonzero = _table(parts, self.table, self.tn, self.k, self.table_delta)
        pix = parts.union(self.mask, self.nplanes, self.planes)
        if self.count != len(pix):
            raise BlobError(f"ids group has {self.count} ids for {len(pix)} pixels")
        id_dtype = _ID_DTYPES[self.id_bytes]
        stream = parts.array(self.ids, id_dtype, self.total, shuffled=True)
        if self.ids_delta:  # stored as differences of successive ids (mod 2**bits)
            plain = stream
            stream = parts.derived(("ids", self.ids, id_dtype.str, self.total), stream.nbytes,
                                   f"part {self.ids} cumulated", lambda: np.cumsum(plain, dtype=id_dtype))
        ids = stream[self.offset : self.offset + self.count]
        return _id_rows(self.rows, want, pix, ids, table, row_nonzero, self.trows, self.k, zeros_ok)


def _masked(parts: Parts, mask: int, n: int, what: str) -> np.ndarray:
    """The n pixels of a group's one-plane mask part."""
    pix = parts.plane_pixels(mask, 1, 0)
    if len(pix) != n:
        raise BlobError(f"{what} mask has {len(pix)} pixels set, its header says {n}")
    return pix


@register
@dataclass(frozen=True)
class Sparse(GroupCodec):
    """A part with the P-bit mask of pixels with a non-zero tuple and a part with their values [C, n]."""

    name: ClassVar[str] = "sparse"
    n: int = 0
    mask: int = 0
    values: int = 0

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> Sparse:
        n = checks.count(data, "n", raster.p, "sparse group")
        return cls(data["rows"], n, raster.ref(data, "mask"), raster.ref(data, "values"))

    def read(self, parts, want, zeros_ok):
        pix = _masked(parts, self.mask, self.n, "sparse group")
        values = parts.array(self.values, np.uint32, len(self.rows) * self.n, shuffled=True).reshape(len(self.rows),
                                                                                                   self.n)
        for i in want:
            yield self.rows[i], pix, values[i]


@register
@dataclass(frozen=True)
class Ratio(GroupCodec):
    """float32 values that are float32(num / den) of integers: a P-bit mask, per masked pixel a den and, per row,
    num as q * den + r with q = round(num / den) (the ground truth flow: a mean of integer displacements)."""

    name: ClassVar[str] = "ratio"
    mask: int = 0
    n: int = 0
    den: int = 0
    den_bytes: int = 1
    q: list[int] = field(default_factory=list)
    q_bytes: int = 1
    r: list[int] = field(default_factory=list)
    r_bytes: int = 1

    @classmethod
    def parse(cls, data: Mapping, raster: Parts) -> Ratio:
        n = checks.count(data, "n", raster.p, "ratio group")
        mask = raster.ref(data, "mask")
        for key, options in (("den_bytes", _ID_DTYPES), ("q_bytes", _NUM_DTYPES), ("r_bytes", _NUM_DTYPES)):
            checks.choice(data, key, options)
        q = checks.index_list(data.get("q"), raster.count, "q part", length=len(data["rows"]))
        r = checks.index_list(data.get("r"), raster.count, "r part", length=len(data["rows"]))
        return cls(data["rows"], mask, n, raster.ref(data, "den"), data["den_bytes"], q, data["q_bytes"], r,
                   data["r_bytes"])

    def read(self, parts, want, zeros_ok):
        pix = _masked(parts, self.mask, self.n, "ratio group")
        n = self.n
        q_dtype, r_dtype = _NUM_DTYPES[self.q_bytes], _NUM_DTYPES[self.r_bytes]
        den_int = parts.array(self.den, _ID_DTYPES[self.den_bytes], n, shuffled=True).astype(np.int64)
        den = den_int.astype(np.float64)
        for i in want:
            q = parts.array(self.q[i], q_dtype, n, shuffled=True).astype(np.int64)
            num = (q * den_int + parts.array(self.r[i], r_dtype, n, shuffled=True)).astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                values = (num / den).astype(np.float32).view(np.uint32)
            if zeros_ok:
                yield self.rows[i], pix, values
                continue
            keep = np.flatnonzero(values != 0)
            yield self.rows[i], pix[keep], values[keep]


def check_groups(groups, c: int) -> list[dict]:
    """The groups of a raster header: a list of {rows, codec, ...} whose rows are distinct channels in [0, c), no
    channel in two groups (a channel in none is +0.0), each codec known (its other fields: GroupCodec.from_dict,
    when a read wants the group's rows)."""
    if not isinstance(groups, list):
        raise BlobError(f"raster groups {str(groups)[:80]!r} are not a list")
    seen: set[int] = set()
    listed = 0
    for g in groups:
        if not isinstance(g, dict):
            raise BlobError(f"raster group {str(g)[:80]!r} is not an object")
        rows = checks.index_list(g.get("rows"), c, "group row")
        if g.get("codec") not in CODECS:
            raise BlobError(f"unknown channel codec {str(g.get('codec'))[:80]!r}")
        listed += len(rows)
        seen.update(rows)
        if len(seen) != listed:
            raise BlobError("raster groups list a channel twice (within a group or in two groups)")
    return groups


def group_rows(codec: GroupCodec, parts: Parts, want: Sequence[int] | None = None,
               zeros_ok: bool = False) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The decoded group row by row: (row, ascending pixel indices, uint32 values there); all other pixels +0.0.

    Values may be one uint32 scalar for all pixels (``bits``). Only the rows at positions `want` of the group's
    rows are decoded (None: all). With `zeros_ok` the listed values may include +0.0 (what a scatter into zeros
    can take: it saves filtering them out). The one place that reads the codecs: dense decoding scatters these,
    packing keeps them.
    """
    want = range(len(codec.rows)) if want is None else want
    if len(want) == 0:
        return iter(())
    return codec.read(parts, want, zeros_ok)


def decode_group(codec: GroupCodec, parts: Parts, out: np.ndarray, want: Sequence[int] | None = None,
                 row_of: np.ndarray | None = None, written: list | None = None) -> None:
    """Write the rows at positions `want` of a group (None: all) into `out`, a uint32 [R, P] array that is all
    zero there (row r goes to out[row_of[r]] when `row_of` is given, else to out[r]); `written` collects (output
    row, pixels) of every store, what a reused buffer must clear."""
    for r, pix, values in group_rows(codec, parts, want, zeros_ok=True):
        r = r if row_of is None else int(row_of[r])
        if written is not None:
            written.append((r, pix))
        out[r][pix] = values
