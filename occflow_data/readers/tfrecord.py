"""TFRecord framing without TensorFlow: a streaming reader (of a local file, a URL or an open file object) that
verifies both CRC-32C checksums, and a writer.

A file is a sequence of frames (SPEC §1): uint64 length (little endian), uint32 masked_crc32c(length bytes),
data[length], uint32 masked_crc32c(data).
"""

from __future__ import annotations

import os
import stat
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO
from collections.abc import Callable, Iterator

import google_crc32c

from ..atomic import replace_durably, temp_path
from ..errors import CorruptRecordError, OccflowError, RecordFormatError
from ..urls.names import is_url
from .limits import LIMITS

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
    try:
        buf = f.read(n)
    except OSError as e:  # an I/O error names the file it read
        if e.filename is not None:
            raise
        raise OSError(e.errno, e.strerror, getattr(f, "name", None)) from e
    return buf if buf is not None else b""


def check_regular_file(path: str | os.PathLike) -> int:
    """The size of `path` if it is a regular file; otherwise RecordFormatError saying what it is.

    Checked before opening: opening a FIFO for reading would wait for a writer forever.
    """
    try:
        st = os.stat(path)
    except OSError as e:
        raise RecordFormatError(f"cannot read: {e.strerror}", path=str(path)) from None
    if not stat.S_ISREG(st.st_mode):
        what = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode)
                or stat.S_ISBLK(st.st_mode) else "not a regular file")
        raise RecordFormatError(f"not a regular file ({what}); give a TFRecord file", path=str(path))
    return st.st_size


def _open(path: str) -> tuple[BinaryIO, int]:
    """The open file and its size, for a local path (a regular file) or a URL (a streaming, retrying reader).

    A local file that cannot be opened is a RecordFormatError (its task rejects the file); a remote object that
    cannot be reached raises the URL layer's OSError (ObjectStoreError), which fails the job instead: a 403 or an
    outage says nothing about the records, and a rerun must read the object anew.
    """
    if is_url(path):
        from ..urls import open_read, stat as stat_url

        info = stat_url(path)
        if not info.is_file:
            raise RecordFormatError("a prefix (a directory), not an object; give a TFRecord object", path=path)
        return open_read(path, size=info.size), info.size
    check_regular_file(path)
    try:
        f = open(path, "rb", buffering=_READ_BUFFER)
    except OSError as e:
        raise RecordFormatError(f"cannot read: {e.strerror}", path=path) from None
    return f, os.fstat(f.fileno()).st_size


def iter_records(
    path: str | os.PathLike,
    on_corrupt: Callable[[OccflowError], None] | None = None,
    max_record_bytes: int = LIMITS.record_bytes,
) -> Iterator[Record]:
    """Stream the records of a TFRecord file, verifying both checksums of every frame.

    Args:
        path: the TFRecord file (uncompressed; a regular file, so a FIFO fails at once instead of blocking), or a
            URL (s3://, gs://, any fsspec protocol: streamed by ranged reads, memory bounded by the record).
        on_corrupt: if None, a corrupt frame raises. Otherwise it is called with the error and reading goes on
            with the next frame when the framing is intact (a data checksum mismatch, a record over
            `max_record_bytes`), or stops when the framing is lost (bad length checksum, truncation). The first
            record is no different from any other.
        max_record_bytes: a frame whose length field says more is skipped unread (RecordFormatError).

    Yields:
        Record(index, offset, data) in file order.

    Raises:
        RecordFormatError: the file is not a regular file, is empty or gzip-compressed, or (without on_corrupt)
            a record is over the size limit.
        CorruptRecordError: a frame is truncated or fails a checksum (naming file, record and byte offset).
        OSError: a remote object cannot be read (occflow_data.urls: not found, denied, or transient faults through
            every retry); never reported to `on_corrupt`, never a corrupt record.
    """
    path = str(path)
    f, size = _open(path)
    with f:
        yield from iter_records_from(f, path, size, on_corrupt, max_record_bytes)


def iter_records_from(
    f: BinaryIO,
    path: str,
    size: int | None = None,
    on_corrupt: Callable[[OccflowError], None] | None = None,
    max_record_bytes: int = LIMITS.record_bytes,
) -> Iterator[Record]:
    """Stream the records of an open binary file positioned at its start (as `iter_records`, which opens one).

    `path` names it in errors; `size` (bytes) lets a truncated frame be told before its bytes are read, and a
    frame over `max_record_bytes` be skipped by seeking. Without it the file is read to its end.
    """

    def fail(err: OccflowError) -> None:
        if on_corrupt is None:
            raise err
        on_corrupt(err)

    if size == 0:
        raise RecordFormatError("empty file: no records", path=path, record=0, offset=0)
    index = offset = 0
    while size is None or offset < size:
        header = _read_exact(f, _HEADER.size)
        if size is None and not header:
            if index == 0:
                raise RecordFormatError("empty file: no records", path=path, record=0, offset=0)
            return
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
        if size is not None and end > size:
            fail(CorruptRecordError(
                f"truncated record: frame of {length} data bytes needs {end - offset} bytes, "
                f"file has {size - offset} left",
                path=path, record=index, offset=offset,
            ))
            return
        if length > max_record_bytes:
            fail(RecordFormatError(
                f"record of {length} bytes is over the limit of {max_record_bytes} bytes a record (skipped unread)",
                path=path, record=index, offset=offset,
            ))
            if size is None:  # no seeking on a stream of unknown size: skip by reading, a bounded piece at a time
                left = length + _FOOTER.size
                while left > 0:
                    piece = _read_exact(f, min(left, _READ_BUFFER))
                    if not piece:
                        return
                    left -= len(piece)
            else:
                f.seek(end)
            index += 1
            offset = end
            continue
        data = _read_exact(f, length)
        footer = _read_exact(f, _FOOTER.size)
        if len(data) != length or len(footer) != _FOOTER.size:
            reason = "file shrank while reading" if size is not None else "end of file inside the frame"
            fail(CorruptRecordError(f"truncated record ({reason})", path=path, record=index, offset=offset))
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
        self._tmp = temp_path(self.path)
        self._file: BinaryIO | None = open(self._tmp, "wb")
        self.num_records = 0

    def write(self, data: bytes) -> int:
        """Append one record; returns the byte offset of its frame."""
        if self._file is None:
            raise OccflowError("write on a closed TFRecordWriter", path=str(self.path))
        offset = self._file.tell()
        header = struct.pack("<Q", len(data))
        try:
            self._file.write(header)
            self._file.write(_FOOTER.pack(masked_crc32c(header)))
            self._file.write(data)
            self._file.write(_FOOTER.pack(masked_crc32c(data)))
        except OSError as e:  # a full disk: say which file
            raise OSError(e.errno, f"{e.strerror} (writing)", str(self.path)) from e
        self.num_records += 1
        return offset

    def close(self) -> None:
        """Flush, fsync and move the finished file into place."""
        if self._file is None:
            return
        try:
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as e:
            self.abort()
            raise OSError(e.errno, f"{e.strerror} (writing)", str(self.path)) from e
        self._file.close()
        self._file = None
        replace_durably(self._tmp, self.path)

    def abort(self) -> None:
        """Discard everything written; `path` is left untouched."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> TFRecordWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
