"""Streaming reads of a remote object: ranged GETs, each checked for its length and retried on its own.

A reader holds at most two chunks (the one being read and the next, fetched in a background thread once the
reading is plainly sequential), so memory is bounded by the chunk size and the record being read, never by the
object. Chunks start small and double up to CHUNK_BYTES, so a caller reading one record of a file (the driver
looking at each input's first scene) fetches about that record, not megabytes ahead.

Every chunk is one `cat_file(path, start, end)`; its bytes must be exactly `end - start` (the object's size is known
from its stat), so a body cut short is a ShortReadError, retried like a 5xx, and never handed to the caller as a
truncated record.
"""

from __future__ import annotations

import io
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from .faults import RetryPolicy, ShortReadError, with_retries

CHUNK_BYTES = 8 << 20
FIRST_CHUNK_BYTES = 64 << 10


class RangeReader(io.RawIOBase):
    """A read-only, seekable binary file over a remote object of known `size` (see the module docstring).

    Example:
        with RangeReader(fs, "bucket/key", size, "s3://bucket/key") as f:
            header = f.read(12)
    """

    def __init__(self, fs: Any, path: str, size: int, url: str, chunk_bytes: int = CHUNK_BYTES,
                 policy: RetryPolicy | None = None):
        super().__init__()
        self._fs, self._path, self.size, self.name = fs, path, int(size), url
        self._max_chunk = max(1, int(chunk_bytes))
        self._next_chunk = min(FIRST_CHUNK_BYTES, self._max_chunk)
        self._policy = policy
        self._pos = 0  # the caller's position
        self._buf = b""  # bytes of the object from _buf_start
        self._buf_start = 0
        self._ahead: tuple[int, int, Future] | None = None  # (start, end, future) of the prefetched chunk
        self._pool: ThreadPoolExecutor | None = None
        self.requests = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self._pos, io.SEEK_END: self.size}[whence]
        self._pos = max(0, base + int(offset))
        return self._pos

    def _fetch(self, start: int, end: int) -> bytes:
        """Bytes [start, end) of the object, exactly, retried on transient faults."""

        def once() -> bytes:
            self.requests += 1
            data = self._fs.cat_file(self._path, start=start, end=end)
            if len(data) != end - start:
                raise ShortReadError(f"got {len(data)} of {end - start} bytes of the range {start}-{end - 1}")
            return bytes(data)

        return with_retries(once, self.name, f"reading bytes {start}-{end - 1}", self._policy)

    def _chunk_after(self, start: int, need: int) -> int:
        """End of the chunk to fetch from `start` when `need` bytes are wanted; chunks grow towards the maximum."""
        size = max(need, self._next_chunk)
        self._next_chunk = min(self._max_chunk, self._next_chunk * 2)
        return min(self.size, start + size)

    def _take_ahead(self, start: int) -> bytes | None:
        """The prefetched chunk if it starts at `start` (else it is dropped)."""
        if self._ahead is None:
            return None
        a_start, _a_end, fut = self._ahead
        self._ahead = None
        if a_start != start:
            fut.cancel()
            return None
        return fut.result()

    def _prefetch(self, start: int) -> None:
        if start >= self.size or self._next_chunk < self._max_chunk:
            return  # only once the reading is sequential and the chunks are at full size
        end = min(self.size, start + self._max_chunk)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="occflow-prefetch")
        self._ahead = (start, end, self._pool.submit(self._fetch, start, end))

    def read(self, n: int = -1) -> bytes:
        if self.closed:
            raise ValueError("read of a closed RangeReader")
        if n is None or n < 0:
            n = self.size - self._pos
        n = max(0, min(n, self.size - self._pos))
        if n == 0:
            return b""
        buf_end = self._buf_start + len(self._buf)
        if not (self._buf_start <= self._pos and self._pos + n <= buf_end):
            # keep what of the buffer is still ahead, fetch the rest
            keep = self._buf[self._pos - self._buf_start:] if self._buf_start <= self._pos < buf_end else b""
            start = self._pos + len(keep)
            parts = [keep]
            while start < self._pos + n:
                data = self._take_ahead(start)
                if data is None:
                    data = self._fetch(start, self._chunk_after(start, self._pos + n - start))
                parts.append(data)
                start += len(data)
            self._buf, self._buf_start = b"".join(parts), self._pos
            self._prefetch(start)
        i = self._pos - self._buf_start
        out = self._buf[i:i + n]
        self._pos += n
        if self._pos - self._buf_start >= self._max_chunk:  # drop what is behind, keep memory at two chunks
            self._buf, self._buf_start = self._buf[self._pos - self._buf_start:], self._pos
        return out

    def readinto(self, b: Any) -> int:
        data = self.read(len(b))
        b[: len(data)] = data
        return len(data)

    def close(self) -> None:
        if self._ahead is not None:
            self._ahead[2].cancel()
            self._ahead = None
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self._buf = b""
        super().close()
