"""CRC-32C checksums of members and of whole shard files (what a manifest records and validate compares)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import google_crc32c

_READ_CHUNK = 1 << 22


def crc32c(data: bytes | memoryview) -> int:
    """CRC-32C (Castagnoli, unmasked) of `data`."""
    return google_crc32c.value(bytes(data))


def crc32c_concat(parts: Iterable[bytes | memoryview]) -> int:
    """CRC-32C of the concatenation of `parts` (a sample's checksum: its members in member order)."""
    c = 0
    for p in parts:
        c = google_crc32c.extend(c, bytes(p))
    return c


def file_crc32c(path: Path) -> tuple[int, int]:
    """(size in bytes, CRC-32C) of a file, read in chunks."""
    c, n = 0, 0
    with open(path, "rb") as f:
        while chunk := f.read(_READ_CHUNK):
            c = google_crc32c.extend(c, chunk)
            n += len(chunk)
    return n, c


def shard_files(path: Path) -> list[list]:
    """[relative path, size, CRC-32C] of every file of a shard (the file itself, or all files of a store directory).

    Paths are relative to the shard's parent directory and use '/', sorted.
    """
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file() or p.is_symlink()) if path.is_dir() else [path]
    return [[p.relative_to(path.parent).as_posix(), *file_crc32c(p)] for p in files]
