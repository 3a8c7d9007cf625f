"""A dataset in an object store (s3://bucket/prefix, gs://..., any fsspec URL) as a Dataset.

metadata.json and the manifest are read whole; each sample's members where the manifest says they are, by ranged
GETs (urls.read_range: length-checked, retried), CRC-checked as on disk. A column subset reads only its members'
bytes. Members that lie close together in one file (a tar shard holds a sample's back to back) are one GET; members
in different files (a zarr shard's arrays) are fetched concurrently, so a sample costs about one round trip.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import PurePosixPath

import pyarrow as pa

from .. import urls
from ..errors import ShardError
from ..format.blob import ShardBlobError
from ..storage.crc32c import crc32c
from . import reader as _reader
from .reader import Dataset
from .names import MANIFEST_NAME, METADATA_NAME, PARTS_DIR


class DatasetURL(str):
    """A dataset prefix URL that joins like a Path (`root / "manifest.parquet"`), for messages and reads."""

    def __truediv__(self, rel: object) -> DatasetURL:
        return DatasetURL(f"{self.rstrip('/')}/{rel}")


def _read_small(url: str, what: str) -> bytes:
    try:
        return urls.read_whole(url)
    except urls.ObjectNotFoundError:
        raise
    except urls.ObjectStoreError as e:
        raise ShardError(f"{what}: {e.strerror}", url) from None


_MERGE_GAP = 1 << 20  # members of one file at most this far apart are read with one GET (the gap read and dropped)
_THREADS = 8


class BucketDataset(Dataset):
    """Dataset over a prefix URL; see Dataset. The URL must carry no secret (credentials come from the storage
    library's own chain)."""

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state["_fetchers"] = None  # threads do not pickle: a DataLoader worker starts its own
        return state

    def members(self, i: int) -> dict[str, bytes]:
        """The raw member bytes of sample i that the columns need, CRC-checked (one GET per file, concurrently)."""
        by_file: dict[int, list[tuple[int, int, int]]] = {}
        for m in self._members:
            by_file.setdefault(int(self._file_of[i, m]), []).append(
                (m, int(self._offsets[i, m]), int(self._sizes[i, m])))

        def fetch(item: tuple[int, list[tuple[int, int, int]]]) -> list[tuple[int, bytes]]:
            file, parts = item
            lo = min(off for _, off, _ in parts)
            hi = max(off + size for _, off, size in parts)
            if len(parts) > 1 and hi - lo <= sum(size for _, _, size in parts) + _MERGE_GAP and lo >= 0:
                span = self._read(file, lo, hi - lo)
                return [(m, span[off - lo:off - lo + size]) for m, off, size in parts]
            return [(m, self._read(file, off, size)) for m, off, size in parts]

        items = sorted(by_file.items())
        if len(items) > 1:
            if getattr(self, "_fetchers", None) is None:
                self._fetchers = ThreadPoolExecutor(_THREADS, thread_name_prefix="occflow-members")
            fetched = [x for got in self._fetchers.map(fetch, items) for x in got]
        else:
            fetched = [x for item in items for x in fetch(item)]
        data = dict(fetched)
        out = {}
        for m in self._members:
            if crc32c(data[m]) != int(self._crcs[i, m]):
                raise ShardBlobError(f"{self._where(i)}: member {self.member_names[m]!r} fails its CRC-32C")
            out[self.member_names[m]] = data[m]
        return out

    def close(self) -> None:
        super().close()
        if getattr(self, "_fetchers", None) is not None:
            self._fetchers.shutdown(wait=False)
            self._fetchers = None

    def _open(self, root) -> Callable[[], pa.Table]:
        try:
            urls.check_url(str(root))
        except urls.SecretInURLError as e:
            raise ShardError(e.reason, e.path) from None
        self.root = DatasetURL(str(root).rstrip("/"))
        self._known_sizes: dict[int, int] = {}
        meta_url = self.root / METADATA_NAME
        try:
            data = _read_small(meta_url, "unreadable metadata")
        except urls.ObjectNotFoundError:
            if urls.list_prefix(self.root / PARTS_DIR):
                raise ShardError("incomplete dataset (no metadata.json, but task parts): a rasterize run is "
                                 "unfinished or was killed; run it again", meta_url) from None
            raise ShardError("dataset has no metadata.json", meta_url) from None
        try:
            meta = json.loads(data)
        except (ValueError, RecursionError) as e:
            raise ShardError(f"unreadable metadata: {e}", meta_url) from None
        if not isinstance(meta, dict):
            raise ShardError("metadata.json is not a JSON object", meta_url)
        self.metadata = meta
        return self._manifest

    def _manifest(self) -> pa.Table:
        import pyarrow.parquet as pq

        url = self.root / MANIFEST_NAME
        try:
            data = _read_small(url, "unreadable manifest")
        except urls.ObjectNotFoundError:
            raise ShardError("dataset has no manifest", url) from None
        try:
            return pq.read_table(pa.BufferReader(data), page_checksum_verification=True)
        except (pa.ArrowException, OSError) as e:
            raise ShardError(f"unreadable manifest: {e}", url) from e

    def _confine(self, rel: str) -> None:
        p = PurePosixPath(rel)
        if not rel or p.is_absolute() or "\\" in rel or any(part in ("..", "") for part in p.parts) or "\x00" in rel \
                or "://" in rel or rel.startswith("~"):
            raise ShardError(f"manifest path {rel!r} leaves the dataset prefix or is not a relative path", self.root)

    def _read(self, file: int, offset: int, size: int) -> bytes:
        url = self.root / self._files[file]
        end = self._known_sizes.get(file)
        if end is None:
            try:
                end = self._known_sizes[file] = urls.stat(url).size
            except urls.ObjectNotFoundError:
                raise ShardError("shard file missing", url) from None
            except urls.ObjectStoreError as e:
                raise ShardError(f"cannot look up the shard file: {e.strerror}", url) from None
        if not (0 <= offset and 0 <= size and offset + size <= end):  # a hostile manifest: checked before reading
            raise ShardError(f"short read: {max(0, end - offset)} of {size} bytes", url, offset=offset)
        try:
            return urls.read_range(url, offset, size)
        except urls.ObjectNotFoundError:
            raise ShardError("shard file missing", url) from None
        except urls.ObjectStoreError as e:
            raise ShardError(f"cannot read bytes [{offset}, {offset + size}): {e.strerror}", url) from None


_reader.URL_DATASET = BucketDataset  # open_dataset's class for URLs (dataset/__init__.py imports this module)
