"""zarr v3 shard stores: every encoded member of every sample, back to back, in one sharded uint8 array.

Layout of ``<task>-<k>.zarr`` (a directory):
- ``zarr.json``: group attributes ``occflow_shard`` = {format, encoding, members, count, dataset}.
- ``data``: uint8 [total bytes], inner chunks of 64 KiB inside shard files of 32 MiB (``data/c/<i>``), no compressor
  (members are already compressed); a byte range reads only the inner chunks it covers.
- ``index``: int64 [count, members, 3] = (byte offset in ``data``, size, CRC-32C) of each member of each sample.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import zarr

from ..errors import ShardError
from .checksums import crc32c

INNER_CHUNK = 1 << 16
SHARD_BYTES = 1 << 25  # a multiple of INNER_CHUNK
ATTRS_KEY = "occflow_shard"
_READ_WINDOW = SHARD_BYTES


class ZarrShardWriter:
    """Appends samples' members to a new store at `path` (the caller renames it into place)."""

    def __init__(self, path: Path, attrs: dict):
        self.path = Path(path)
        self._attrs = attrs
        self._group = zarr.open_group(str(self.path), mode="w-")
        self._data = self._group.create_array(
            "data", shape=(0,), dtype="uint8", chunks=(INNER_CHUNK,), shards=(SHARD_BYTES,),
            compressors=None, filters=None, fill_value=0,
        )
        self._buf = bytearray()
        self._flushed = 0  # bytes written to `data`, always a multiple of SHARD_BYTES until close
        self._index: list[list[tuple[int, int, int]]] = []
        self.member_names: list[str] | None = None

    def add(self, members: dict[str, bytes]) -> list[int]:
        """Append one sample; returns each member's byte offset in `data`."""
        names = list(members)
        if self.member_names is None:
            self.member_names = names
        elif names != self.member_names:
            raise ValueError(f"{self.path}: sample members {names} differ from the shard's {self.member_names}")
        offsets, rows = [], []
        for b in members.values():
            off = self._flushed + len(self._buf)
            self._buf += b
            offsets.append(off)
            rows.append((off, len(b), crc32c(b)))
        self._index.append(rows)
        while len(self._buf) >= SHARD_BYTES:  # write whole zarr shards only: no read-modify-write
            self._write(bytes(self._buf[:SHARD_BYTES]))
            del self._buf[:SHARD_BYTES]
        return offsets

    def _write(self, chunk: bytes) -> None:
        start = self._flushed
        self._data.resize((start + len(chunk),))
        self._data[start:] = np.frombuffer(chunk, np.uint8)
        self._flushed += len(chunk)

    def close(self) -> None:
        """Write the last partial shard, the index and the attributes."""
        if self._buf:
            self._write(bytes(self._buf))
            self._buf = bytearray()
        n, m = len(self._index), len(self.member_names or [])
        index = np.asarray(self._index, np.int64).reshape(n, m, 3)
        arr = self._group.create_array("index", shape=index.shape, dtype="int64", chunks=index.shape or (1,),
                                       fill_value=0)
        if index.size:
            arr[...] = index
        self._group.attrs[ATTRS_KEY] = {**self._attrs, "members": self.member_names or [], "count": n}


class ZarrShardReader:
    """Byte-range and sequential access to a zarr shard store; opens nothing until first used (picklable)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._group = None

    def __getstate__(self) -> dict:
        return {"path": self.path, "_group": None}

    def _open(self):
        if self._group is None:
            if not (self.path / "zarr.json").is_file():
                raise ShardError("zarr shard store missing or incomplete (no zarr.json)", self.path)
            self._group = zarr.open_group(str(self.path), mode="r")
        return self._group

    @property
    def attrs(self) -> dict:
        attrs = self._open().attrs.get(ATTRS_KEY)
        if attrs is None:
            raise ShardError(f"not an occflow shard store (no {ATTRS_KEY!r} attribute)", self.path)
        return dict(attrs)

    def index(self) -> np.ndarray:
        """int64 [count, members, 3] (offset, size, crc32c)."""
        return np.asarray(self._open()["index"][...])

    def read(self, offset: int, size: int) -> memoryview:
        """Bytes [offset, offset+size) of the data array."""
        data = self._open()["data"]
        if offset < 0 or offset + size > data.shape[0]:
            raise ShardError(f"byte range [{offset}, {offset + size}) outside the data array of {data.shape[0]} bytes",
                             self.path)
        return memoryview(np.asarray(data[offset : offset + size])).cast("B")

    def close(self) -> None:
        self._group = None


def iter_zarr_members(path: Path) -> Iterator[tuple[int, dict[str, memoryview], dict[str, int]]]:
    """(index in shard, member name -> bytes, member name -> offset in data) per sample, each member CRC-checked."""
    reader = ZarrShardReader(path)
    names = reader.attrs["members"]
    index = reader.index()
    i, n = 0, len(index)
    while i < n:
        start = int(index[i, 0, 0]) if index.shape[1] else 0
        j = i + 1
        while j < n and int(index[j, -1, 0] + index[j, -1, 1]) - start <= _READ_WINDOW:
            j += 1
        stop = int(index[j - 1, -1, 0] + index[j - 1, -1, 1]) if index.shape[1] else start
        window = reader.read(start, stop - start)
        for k in range(i, j):
            members = {}
            for nm, (o, s, c) in zip(names, index[k]):
                members[nm] = window[int(o) - start : int(o + s) - start]
                if crc32c(members[nm]) != int(c):
                    raise ShardError(f"sample {k}: member {nm!r} fails its CRC-32C", path)
            yield k, members, {nm: int(o) for nm, o in zip(names, index[k, :, 0])}
        i = j
