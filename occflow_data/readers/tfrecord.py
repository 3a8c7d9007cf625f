"""TFRecord framing without TensorFlow: a streaming reader that verifies both CRC-32C checksums, and a writer.

A file is a sequence of frames (SPEC §1): uint64 length (little endian), uint32 masked_crc32c(length bytes),
data[length], uint32 masked_crc32c(data).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Iterator

import google_crc32c

from ..errors import CorruptRecordError, OccflowError, RecordFormatError

_HEADER = struct.Struct("<QI")
_FOOTER = struct.Struct("<I")
_MASK_DELTA = 0xA282EAD8
_GZIP_MAGIC = b"\x1f\x8b"
_READ_BUFFER = 1 << 20


@dataclass(frozen=True)
class Record:
    """One TFRecord frame: its 0-based index in the file, the byte offset of its frame, and its payload."""

    index: int
    offset: int
    data: bytes


def masked_crc32c(data: bytes) -> int:
    """The masked CRC-32C TFRecord stores: ((c >> 15) | (c << 17)) + 0xa282ead8 mod 2^32."""
    c = google_crc32c.value(data)
    return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + _MASK_DELTA) & 0xFFFFFFFF


def _read_exact(f: BinaryIO, n: int) -> bytes:
    buf = f.read(n)
    return buf if buf is not None else b""


def iter_records(
    path: str | os.PathLike, on_corrupt: Callable[[CorruptRecordError], None] | None = None
) -> Iterator[Record]:
    """Stream the records of a TFRecord file, verifying both checksums of every frame.

    Args:
        path: the TFRecord file (uncompressed).
        on_corrupt: if None, a corrupt frame raises. Otherwise it is called with the error and reading goes on
            with the next frame when the framing is intact (a data checksum mismatch), or stops when the
            framing is lost (bad length checksum, truncation).

    Yields:
        Record(index, offset, data) in file order.

    Raises:
        RecordFormatError: the file is empty or gzip-compressed.
        CorruptRecordError: a frame is truncated or fails a checksum (naming file, record and byte offset).
    """
    path = str(path)

    def fail(err: CorruptRecordError) -> None:
        if on_corrupt is None:
            raise err
        on_corrupt(err)

    with open(path, "rb", buffering=_READ_BUFFER) as f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise RecordFormatError("empty file: no records", path=path, record=0, offset=0)
        index = offset = 0
        while offset < size:
            header = _read_exact(f, _HEADER.size)
            if len(header) < _HEADER.size:
                fail(CorruptRecordError(
                    f"truncated frame header: {len(header)} of {_HEADER.size} bytes before end of file",
                    path=path, record=index, offset=offset,
                ))
                return
            if index == 0 and header[:2] == _GZIP_MAGIC:
                raise RecordFormatError(
                    "gzip-compressed TFRecord files are not supported; decompress it first",
                    path=path, record=0, offset=0,
                )
            length, length_crc = _HEADER.unpack(header)
            if masked_crc32c(header[:8]) != length_crc:
                fail(CorruptRecordError(
                    f"length checksum mismatch (length field reads {length}): not a TFRecord frame or corrupted",
                    path=path, record=index, offset=offset,
                ))
                return
            end = offset + _HEADER.size + length + _FOOTER.size
            if end > size:
                fail(CorruptRecordError(
                    f"truncated record: frame of {length} data bytes needs {end - offset} bytes, "
                    f"file has {size - offset} left",
                    path=path, record=index, offset=offset,
                ))
                return
            data = _read_exact(f, length)
            footer = _read_exact(f, _FOOTER.size)
            if len(data) != length or len(footer) != _FOOTER.size:
                fail(CorruptRecordError("truncated record (file shrank while reading)", path=path, record=index,
                                        offset=offset))
                return
            if masked_crc32c(data) != _FOOTER.unpack(footer)[0]:
                fail(CorruptRecordError(
                    f"data checksum mismatch in a record of {length} bytes", path=path, record=index, offset=offset
                ))
            else:
                yield Record(index=index, offset=offset, data=data)
            index += 1
            offset = end


class TFRecordWriter:
    """Write TFRecord frames to `path`; the file appears under its name only when the writer closes cleanly.

    Example:
        with TFRecordWriter("out.tfrecord") as w:
            w.write(scenario.SerializeToString())
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        self._file: BinaryIO | None = open(self._tmp, "wb")
        self.num_records = 0

    def write(self, data: bytes) -> int:
        """Append one record; returns the byte offset of its frame."""
        if self._file is None:
            raise OccflowError("write on a closed TFRecordWriter", path=str(self.path))
        offset = self._file.tell()
        header = struct.pack("<Q", len(data))
        self._file.write(header)
        self._file.write(_FOOTER.pack(masked_crc32c(header)))
        self._file.write(data)
        self._file.write(_FOOTER.pack(masked_crc32c(data)))
        self.num_records += 1
        return offset

    def close(self) -> None:
        """Flush, fsync and move the finished file into place."""
        if self._file is None:
            return
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._file = None
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Discard everything written; `path` is left untouched."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "TFRecordWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
