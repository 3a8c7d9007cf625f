"""The `.ofb` container (v2) and zstd with sizes checked before anything is allocated (docs/ENCODING.md).

    b"OFB2" | uint32 LE header length | UTF-8 JSON header | part 0 | part 1 | ...

The header is a JSON object with at least `kind` and `parts` (the byte length of every part). Every part is one
zstd frame that declares its decompressed size, or zero bytes. Readers are given hostile bytes: every length is
checked against the bytes that exist and every frame's declared size against what its reader expects before a
byte is decompressed, and a frame never inflates beyond its declared size.
"""

from __future__ import annotations

import contextlib
import json
import struct
from collections.abc import Iterator

import numcodecs
import numpy as np

from ..errors import ShardError

MAGIC = b"OFB2"
MAX_HEADER_BYTES = 1 << 20
ZSTD_MAGIC = 0xFD2FB528
_zstd = {level: numcodecs.Zstd(level=level) for level in (1, 3, 6, 9)}


class BlobError(ValueError):
    """Malformed or hostile bytes of a stored sample: the one error type every occflow decoder raises for bad data
    (the zarr codec, the webdataset handler, Dataset and the shard readers: docs/ENCODING.md, "Reading safely")."""


class ShardBlobError(ShardError, BlobError):
    """Bad bytes of a sample read from a shard: a ShardError naming the shard and sample, and a BlobError."""


@contextlib.contextmanager
def blob_errors(what: str) -> Iterator[None]:
    """Any failure of a decode inside as a BlobError naming `what` (a check that missed a malformed value still
    surfaces as the one documented type: the fuzz tests look for these); MemoryError passes."""
    try:
        yield
    except (BlobError, MemoryError):
        raise
    except Exception as e:
        raise BlobError(f"malformed {what} ({type(e).__name__}: {str(e)[:200]})") from e


def compress(data: bytes | np.ndarray, level: int = 3) -> bytes:
    """One zstd frame (declaring its size) of `data`; empty input gives empty output."""
    if isinstance(data, np.ndarray):
        data = np.ascontiguousarray(data)
        if data.size == 0:
            return b""
    elif len(data) == 0:
        return b""
    codec = _zstd.get(level) or _zstd.setdefault(level, numcodecs.Zstd(level=level))
    return bytes(codec.encode(data))


def frame_content_size(frame: bytes | memoryview) -> int:
    """The decompressed size a zstd frame declares in its header (BlobError if it declares none or is malformed)."""
    mv = memoryview(frame)
    if len(mv) < 6:
        raise BlobError(f"zstd frame of {len(mv)} bytes is too short")
    (magic,) = struct.unpack_from("<I", mv, 0)
    if magic != ZSTD_MAGIC:
        raise BlobError(f"part is not a zstd frame (magic {magic:#x})")
    fhd = mv[4]
    fcs_flag, single, dict_flag = fhd >> 6, (fhd >> 5) & 1, fhd & 3
    pos = 5 + (0 if single else 1) + (0, 1, 2, 4)[dict_flag]
    width = (1 if single else 0, 2, 4, 8)[fcs_flag]
    if width == 0:
        raise BlobError("zstd frame does not declare its decompressed size")
    if len(mv) < pos + width:
        raise BlobError("zstd frame header is truncated")
    raw = bytes(mv[pos : pos + width])
    value = int.from_bytes(raw, "little")
    return value + 256 if width == 2 else value


def decompress(part: bytes | memoryview, expected: int, what: str = "part") -> bytes:
    """The bytes of one frame, which must declare and hold exactly `expected` bytes (b"" for an empty part)."""
    if len(part) == 0:
        if expected != 0:
            raise BlobError(f"{what} is empty, expected {expected} bytes")
        return b""
    declared = frame_content_size(part)
    if declared != expected:
        raise BlobError(f"{what} declares {declared} bytes, expected {expected}")
    try:
        out = _zstd[1].decode(part)
    except (RuntimeError, ValueError, TypeError) as e:  # numcodecs' report of a corrupt frame
        raise BlobError(f"{what} is a corrupt zstd frame: {e}") from None
    if len(out) != expected:
        raise BlobError(f"{what} inflated to {len(out)} bytes, expected {expected}")
    return bytes(out)


def pack_blob(header: dict, parts: list[bytes]) -> bytes:
    """MAGIC | u32 header length | JSON header (with the part sizes) | parts."""
    head = json.dumps({**header, "parts": [len(p) for p in parts]}, separators=(",", ":")).encode()
    return b"".join([MAGIC, struct.pack("<I", len(head)), head, *parts])


def read_header(blob: bytes | memoryview) -> tuple[dict, int]:
    """(header, byte offset of part 0) of a blob, checking magic and lengths (BlobError)."""
    mv = memoryview(blob)
    if len(mv) < 8 or bytes(mv[:4]) != MAGIC:
        raise BlobError(f"not an occflow v2 blob (starts {bytes(mv[:4])!r}, expected {MAGIC!r})")
    (hlen,) = struct.unpack_from("<I", mv, 4)
    if hlen > MAX_HEADER_BYTES or 8 + hlen > len(mv):
        raise BlobError(f"blob header of {hlen} bytes does not fit the blob of {len(mv)}")
    try:
        header = json.loads(bytes(mv[8 : 8 + hlen]))
    except (ValueError, RecursionError) as e:  # (RecursionError: a header nested thousands deep)
        raise BlobError(f"blob header is not JSON: {type(e).__name__}: {str(e)[:200]}") from None
    if not isinstance(header, dict) or not isinstance(header.get("parts"), list) or "kind" not in header:
        raise BlobError("blob header lacks kind or parts")
    if not isinstance(header["kind"], str):
        raise BlobError(f"blob kind {str(header['kind'])[:80]!r} is not a name")
    sizes = header["parts"]
    if not all(type(n) is int and n >= 0 for n in sizes):
        raise BlobError("blob part sizes must be non-negative integers")
    if 8 + hlen + sum(sizes) != len(mv):
        raise BlobError(f"blob has {len(mv)} bytes, its header describes {8 + hlen + sum(sizes)}")
    return header, 8 + hlen


def unpack_blob(blob: bytes | memoryview) -> tuple[dict, list[memoryview]]:
    """(header, parts as views of `blob`)."""
    header, pos = read_header(blob)
    mv = memoryview(blob)
    parts = []
    for n in header["parts"]:
        parts.append(mv[pos : pos + n])
        pos += n
    return header, parts


def shuffle_bytes(x: np.ndarray) -> np.ndarray:
    """The k-th byte of every item together (k = 0, 1, ...): helps zstd on floats and wide integers."""
    x = np.ascontiguousarray(x)
    return np.ascontiguousarray(x.view(np.uint8).reshape(-1, x.dtype.itemsize).T)


def unshuffle_bytes(b: bytes, dtype: np.dtype, count: int) -> np.ndarray:
    """Inverse of shuffle_bytes: `count` items of `dtype`."""
    dtype = np.dtype(dtype)
    return np.ascontiguousarray(np.frombuffer(b, np.uint8).reshape(dtype.itemsize, count).T).view(dtype).reshape(count)
