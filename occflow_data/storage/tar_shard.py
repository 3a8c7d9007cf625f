"""webdataset tar shards: one tar member per encoded sample member, named ``<index:06d>.<member>``.

Members are written with fixed metadata (mtime 0, mode 0444, uid/gid 0) in the ustar format, so equal samples give
equal bytes. The data offset of every member is recorded, so one sample is read with a seek and a read (as `wids`).
"""

from __future__ import annotations

import io
import tarfile
from collections.abc import Iterator
from pathlib import Path

from ..errors import ShardError

BLOCK = tarfile.BLOCKSIZE


def sample_key(index: int) -> str:
    """The webdataset key of the index-th sample of a shard (no dots)."""
    return f"{index:06d}"


class TarShardWriter:
    """Appends samples' members to a new tar file at `path` (the caller renames it into place)."""

    def __init__(self, path: Path, attrs: dict | None = None):
        self.path = Path(path)
        self._file = open(self.path, "xb")
        self._tar = tarfile.open(fileobj=self._file, mode="w", format=tarfile.USTAR_FORMAT)
        self._count = 0
        self.member_names: list[str] | None = None

    def add(self, members: dict[str, bytes]) -> list[int]:
        """Append one sample; returns each member's data offset in the tar file."""
        names = list(members)
        if self.member_names is None:
            self.member_names = names
        elif names != self.member_names:
            raise ValueError(f"{self.path}: sample members {names} differ from the shard's {self.member_names}")
        key = sample_key(self._count)
        offsets = []
        for name, data in members.items():
            info = tarfile.TarInfo(f"{key}.{name}")
            info.size, info.mtime, info.mode, info.uid, info.gid = len(data), 0, 0o444, 0, 0
            self._tar.addfile(info, io.BytesIO(data))
            offsets.append(self._tar.offset - -(-len(data) // BLOCK) * BLOCK)
        self._count += 1
        return offsets

    def close(self) -> None:
        """Finish the archive (end-of-archive blocks) and flush it to disk."""
        import os

        self._tar.close()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()


class TarShardReader:
    """Byte-range access to a tar shard; opens the file on first use (picklable)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._file = None

    def __getstate__(self) -> dict:
        return {"path": self.path, "_file": None}

    def read(self, offset: int, size: int) -> memoryview:
        """Bytes [offset, offset+size) of the tar file."""
        if self._file is None:
            try:
                self._file = open(self.path, "rb")
            except FileNotFoundError:
                raise ShardError("tar shard missing", self.path) from None
        self._file.seek(offset)
        data = self._file.read(size)
        if len(data) != size:
            raise ShardError(f"short read: {len(data)} of {size} bytes", self.path, offset=offset)
        return memoryview(data)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def iter_tar_members(path: Path) -> Iterator[tuple[int, dict[str, memoryview], dict[str, int]]]:
    """(index in shard, member name -> bytes, member name -> data offset) for every sample, streaming the tar."""
    path = Path(path)
    key, members, offsets, index = None, {}, {}, -1
    try:
        with tarfile.open(path, mode="r:") as tar:
            for info in tar:
                if not info.isfile():
                    raise ShardError(f"tar member {info.name!r} is not a regular file", path, offset=info.offset)
                k, sep, name = info.name.partition(".")
                if not sep:
                    raise ShardError(f"tar member {info.name!r} has no '<key>.<member>' name", path, offset=info.offset)
                if k != key:
                    if key is not None:
                        yield index, members, offsets
                    key, members, offsets, index = k, {}, {}, index + 1
                    if k != sample_key(index):
                        raise ShardError(f"tar member {info.name!r}: expected sample key {sample_key(index)}", path,
                                         offset=info.offset)
                members[name] = memoryview(tar.extractfile(info).read())
                offsets[name] = info.offset_data
    except tarfile.TarError as e:
        raise ShardError(f"malformed tar: {e}", path) from e
    except FileNotFoundError:
        raise ShardError("tar shard missing", path) from None
    if key is not None:
        yield index, members, offsets
