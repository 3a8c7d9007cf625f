"""webdataset tar shards: one tar member per sample member, named ``<key>.<member>`` with key = the scenario id
made safe for file names (schema.ids.id_filename), so keys are unique across a dataset of unique scenario ids; a
key that would make a member name longer than a tar name holds (100 bytes) is shortened the same way (safe
characters + "+" + 16 hex digits of the id's SHA-256), so any id the readers accept (up to 256 characters) is stored.

Members are written with fixed metadata (mtime 0, mode 0444, uid/gid 0) in the ustar format, so equal samples give
equal bytes. The data offset of every member is recorded, so one sample is read with a seek and a read.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import tarfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from ..errors import ShardError
from ..format.members import tar_members
from ..schema.ids import id_filename
from .container import ShardWriter

BLOCK = tarfile.BLOCKSIZE
MAX_MEMBER_BYTES = 1 << 30


NAME_BYTES = tarfile.LENGTH_NAME  # a ustar member name; without a "/" in it no prefix field can take the rest
_DIGEST_CHARS = 16


def sample_key(scenario_id: str, used: set[str], longest_member: int = 0) -> str:
    """The webdataset key of a sample: id_filename(scenario_id), shortened where "<key>.<member>" would be longer
    than NAME_BYTES for a member name of `longest_member` characters; a repeat within the shard gets '-<n>'."""
    budget = NAME_BYTES - 1 - longest_member
    if budget < _DIGEST_CHARS + 8:
        raise ValueError(f"a sample member name of {longest_member} characters leaves no room for a tar key")
    key = id_filename(scenario_id)
    if len(key) > budget:
        digest = hashlib.sha256(scenario_id.encode("utf-8", "surrogatepass")).hexdigest()[:_DIGEST_CHARS]
        stem = re.sub(r"[^A-Za-z0-9_-]+", "_", scenario_id).strip("_")[: budget - _DIGEST_CHARS - 1] or "id"
        key = f"{stem}+{digest}"
    n, base = 1, key
    while key in used:
        suffix = f"-{n}"
        key, n = f"{base[: budget - len(suffix)]}{suffix}", n + 1
    used.add(key)
    return key


class TarShardWriter(ShardWriter):
    """Appends samples' members to a new tar file at `path` (the caller renames it into place); `attrs` (what a
    zarr shard records in its group) has no place in a tar: the dataset's metadata.json holds it."""

    def __init__(self, path: Path, attrs: dict | None = None):
        super().__init__(path)
        self._file = open(self.path, "xb")
        self._tar = tarfile.open(fileobj=self._file, mode="w", format=tarfile.USTAR_FORMAT)
        self._keys: set[str] = set()

    def members(self, values: Mapping[str, object]) -> dict[str, bytes]:
        return tar_members(values)

    def append(self, members: dict[str, bytes], scenario_id: str) -> tuple[list[str], list[int]]:
        """Write one sample; returns (the file of each member, relative to the shard: "", its data offsets)."""
        names = list(members)
        key = sample_key(scenario_id, self._keys, max(len(name.encode()) for name in names))
        offsets = []
        for name, data in members.items():
            info = tarfile.TarInfo(f"{key}.{name}")
            info.size, info.mtime, info.mode, info.uid, info.gid = len(data), 0, 0o444, 0, 0
            self._tar.addfile(info, io.BytesIO(data))
            offsets.append(self._tar.offset - -(-len(data) // BLOCK) * BLOCK)
        return [""] * len(names), offsets

    def close(self) -> None:
        """Finish the archive (end-of-archive blocks) and flush it to disk."""
        self._tar.close()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        self._file.close()


def iter_tar_members(path: Path) -> Iterator[tuple[int, dict[str, memoryview], dict[str, int]]]:
    """(index in shard, member name -> bytes, member name -> data offset) for every sample, streaming the tar.

    A sample is the run of consecutive members sharing a key (the name up to its first dot), as webdataset groups
    them. ShardError for links, non-files, names with a path or without a key, or oversized members.
    """
    path = Path(path)
    key, members, offsets, index = None, {}, {}, -1
    try:
        with tarfile.open(path, mode="r:") as tar:
            for info in tar:
                if not info.isfile():
                    raise ShardError(f"tar member {info.name!r} is not a regular file", path, offset=info.offset)
                k, sep, name = info.name.partition(".")
                if not sep or not k or "/" in info.name or "\\" in info.name:
                    raise ShardError(
                        f"tar member {info.name!r} is not named '<key>.<member>'", path, offset=info.offset
                    )
                if info.size > MAX_MEMBER_BYTES:
                    raise ShardError(f"tar member {info.name!r} declares {info.size} bytes", path, offset=info.offset)
                if k != key:
                    if key is not None:
                        yield index, members, offsets
                    key, members, offsets, index = k, {}, {}, index + 1
                if name in members:
                    raise ShardError(f"tar member {info.name!r} repeats in its sample", path, offset=info.offset)
                members[name] = memoryview(tar.extractfile(info).read())
                offsets[name] = info.offset_data
    except tarfile.TarError as e:
        raise ShardError(f"malformed tar: {e}", path) from e
    except FileNotFoundError:
        raise ShardError("tar shard missing", path) from None
    if key is not None:
        yield index, members, offsets
