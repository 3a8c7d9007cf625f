"""Operations on a file named by a local path or a URL: stat and fingerprint, expand globs, open for streaming
reads, and the writes an object store allows (whole objects, create-if-absent, exact deletes, prefix listings).

Local paths never import fsspec. Every remote call goes through `with_retries` (faults.py): transient faults are
retried, permanent ones raise an ObjectStoreError naming the URL (secrets redacted).
"""

from __future__ import annotations

import errno
import glob as _glob
import hashlib
import os
import stat as _stat
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from ..atomic import temp_path, write_bytes_atomic
from .faults import ObjectNotFoundError, ObjectStoreError, RetryPolicy, ShortReadError, with_retries
from .filesystems import filesystem
from .names import is_url, local_path
from .reads import CHUNK_BYTES, RangeReader

_FINGERPRINT_BYTES = 1 << 20
_ATOMIC_CREATE = ("S3FileSystem", "GCSFileSystem")  # fsspec's default `mode="create"` checks, then writes


@dataclass(frozen=True)
class ObjectInfo:
    """What a stat of a file or object says.

    Fields:
        url: the name as given (a path or a URL).
        size: bytes.
        is_file: a file / object (False: a directory, a prefix, a bucket).
        etag: the store's entity tag (S3 ETag without quotes), when it has one.
        generation: the object's generation (GCS) or version id (versioned S3 buckets), when it has one.
        mtime_ns: modification time (local files; None for objects, whose identity is etag / generation).
    """

    url: str
    size: int
    is_file: bool
    etag: str | None = None
    generation: str | None = None
    mtime_ns: int | None = None


def _rebuild(url: str, name: str) -> str:
    """The URL of `name`, a path of the filesystem behind `url` (same protocol spelling, same chain)."""
    if "://" in name:
        return name
    chain, _, last = url.rpartition("::")
    scheme = last.split("://", 1)[0]
    return f"{chain}{'::' if chain else ''}{scheme}://{name.lstrip('/')}"


def _info_of(url: str, info: dict[str, Any]) -> ObjectInfo:
    etag = info.get("ETag", info.get("etag"))
    generation = info.get("generation") or info.get("VersionId") or info.get("version_id")
    return ObjectInfo(url=url, size=int(info.get("size") or 0), is_file=info.get("type") == "file",
                      etag=None if etag is None else str(etag).strip('"'),
                      generation=None if generation is None else str(generation))


def stat(url: str, policy: RetryPolicy | None = None) -> ObjectInfo:
    """Size and identity of a local file or a remote object, fresh (never from a listing cache).

    Raises:
        FileNotFoundError (ObjectNotFoundError for URLs), PermissionError (ObjectAccessError), ObjectStoreError.
    """
    if not is_url(url):
        st = os.stat(local_path(url))
        return ObjectInfo(url=url, size=st.st_size, is_file=_stat.S_ISREG(st.st_mode), mtime_ns=st.st_mtime_ns)
    fs, path = filesystem(url)

    def once() -> dict:
        fs.invalidate_cache(path)
        return fs.info(path)

    return _info_of(url, with_retries(once, url, "looking it up", policy))


def exists(url: str, policy: RetryPolicy | None = None) -> bool:
    """Whether a file / object (or directory / prefix) is there."""
    if not is_url(url):
        return os.path.exists(local_path(url))
    try:
        stat(url, policy)
    except ObjectNotFoundError:
        return False
    return True


def fingerprint(url: str, policy: RetryPolicy | None = None) -> dict:
    """What tells a changed object cheaply: its size and etag / generation; for stores that have neither, the
    SHA-256 of its first and last MiB (two ranged reads)."""
    info = stat(url, policy)
    if info.generation is not None or info.etag is not None:
        key = "generation" if info.generation is not None else "etag"
        return {"size": info.size, key: info.generation if info.generation is not None else info.etag}
    with open_read(url, policy=policy, size=info.size) as f:
        h = hashlib.sha256(f.read(_FINGERPRINT_BYTES))
        if info.size > _FINGERPRINT_BYTES:
            f.seek(max(_FINGERPRINT_BYTES, info.size - _FINGERPRINT_BYTES))
            h.update(f.read(_FINGERPRINT_BYTES))
    return {"size": info.size, "sha256_head_tail": h.hexdigest()}


def has_magic(pattern: str) -> bool:
    """Whether a path or URL holds glob characters (* ? [)."""
    return _glob.has_magic(pattern)


def expand(pattern: str, policy: RetryPolicy | None = None) -> list[str]:
    """The URLs of the objects a URL names or a URL glob matches (`**` crosses '/'), sorted; files only.

    Raises:
        ObjectNotFoundError: a URL without glob characters names no object (or names a prefix: message says so).
        ObjectAccessError, ObjectStoreError: as `stat`.
    """
    fs, path = filesystem(pattern)
    if not has_magic(path):
        info = stat(pattern, policy)
        if not info.is_file:
            raise ObjectNotFoundError(errno.EISDIR, "a prefix (a directory), not an object: for the objects under it "
                                      "give a glob, e.g. '<prefix>/*'", pattern)
        return [pattern]

    def once() -> dict:
        fs.invalidate_cache()
        return fs.glob(path, detail=True)

    found = with_retries(once, pattern, "listing (glob)", policy)
    return sorted(_rebuild(pattern, name) for name, info in found.items() if info.get("type") == "file")


def list_prefix(url: str, policy: RetryPolicy | None = None, name_prefix: str = "") -> list[ObjectInfo]:
    """Every file / object under a directory / prefix, recursively, sorted by name (none if there is none); with
    `name_prefix`, only those whose name below `url` starts with it (one listing of just those on S3 and GCS)."""
    if not is_url(url):
        root = Path(local_path(url))
        if not root.is_dir():
            return []
        return [stat(str(p)) for p in sorted(root.rglob("*"))
                if p.is_file() and p.relative_to(root).as_posix().startswith(name_prefix)]
    fs, path = filesystem(url)
    base = path.rstrip("/") + "/"

    def once() -> dict:
        fs.invalidate_cache(path)
        if not name_prefix:
            return fs.find(base, detail=True)
        if any(c.__name__ in _ATOMIC_CREATE for c in type(fs).__mro__):  # s3fs and gcsfs list by key prefix
            found = fs.find(base, detail=True, prefix=name_prefix)
        else:
            found = fs.find(base, detail=True)
        return {k: v for k, v in found.items() if k.split(base, 1)[-1].startswith(name_prefix)}

    try:
        found = with_retries(once, url, "listing", policy)
    except ObjectNotFoundError:
        return []
    return [_info_of(_rebuild(url, name), info) for name, info in sorted(found.items()) if info.get("type") == "file"]


def open_read(url: str, policy: RetryPolicy | None = None, size: int | None = None,
              chunk_bytes: int = CHUNK_BYTES) -> BinaryIO:
    """A binary file to stream a local file or a remote object from (a RangeReader for URLs: ranged, checked,
    retried reads; memory bounded by two chunks). `size` skips the stat when the caller knows it."""
    if not is_url(url):
        return open(local_path(url), "rb", buffering=1 << 20)
    fs, path = filesystem(url)
    if size is None:
        info = stat(url, policy)
        if not info.is_file:
            raise ObjectNotFoundError(errno.EISDIR, "a prefix (a directory), not an object", url)
        size = info.size
    return RangeReader(fs, path, size, url, chunk_bytes=chunk_bytes, policy=policy)  # type: ignore[return-value]


def read_whole(url: str, policy: RetryPolicy | None = None) -> bytes:
    """All bytes of a (small) file or object."""
    if not is_url(url):
        return Path(local_path(url)).read_bytes()
    with open_read(url, policy) as f:
        return f.read()


def read_range(url: str, offset: int, size: int, policy: RetryPolicy | None = None) -> bytes:
    """The `size` bytes at `offset` of a remote object (one ranged GET, its length checked, retried): a member of
    a shard read where the manifest says it is. Local paths: one pread."""
    if size <= 0:
        return b""
    if not is_url(url):
        with open(local_path(url), "rb") as f:
            f.seek(offset)
            data = f.read(size)
        if len(data) != size:
            raise ShortReadError(errno.EIO, f"short read: {len(data)} of {size} bytes at {offset}", url)
        return data
    fs, path = filesystem(url)

    def once() -> bytes:
        data = fs.cat_file(path, start=offset, end=offset + size)
        if len(data) != size:
            raise ShortReadError(errno.EIO, f"short read: {len(data)} of {size} bytes at {offset}", url)
        return data

    return with_retries(once, url, f"reading bytes {offset}-{offset + size - 1}", policy)


def download(url: str, dest: Path, policy: RetryPolicy | None = None, threads: int = 16) -> int:
    """Copy an object, or every object under a prefix, to local `dest` (a file, or a directory holding the
    prefix's objects at their relative names); streamed (memory bounded by two read chunks per thread). Returns
    the number of bytes; 0 objects found is ObjectNotFoundError."""
    import shutil
    from concurrent.futures import ThreadPoolExecutor

    dest = Path(dest)
    info = None
    try:
        info = stat(url, policy)
    except ObjectNotFoundError:
        pass
    if info is not None and info.is_file:
        items = [(url, dest, info.size)]
    else:
        base = url.rstrip("/") + "/"
        items = [(o.url, dest / o.url[len(base):], o.size) for o in list_prefix(url, policy) if o.url.startswith(base)]
    if not items:
        raise ObjectNotFoundError(errno.ENOENT, "no such object or prefix", url)

    def copy(item: tuple[str, Path, int]) -> int:
        src, target, size = item
        target.parent.mkdir(parents=True, exist_ok=True)
        with open_read(src, policy, size=size) as f, open(target, "wb") as out:
            shutil.copyfileobj(f, out, 1 << 20)
        return size

    with ThreadPoolExecutor(max(1, min(threads, len(items)))) as pool:
        return sum(pool.map(copy, items))


def write_whole(url: str, data: bytes, policy: RetryPolicy | None = None) -> None:
    """Write a whole file / object: readers see the old bytes or the new, never a part (local: temp + rename;
    object stores: one PUT, or a multipart upload completed at once). Retried on transient faults (a PUT of the
    same bytes is idempotent)."""
    if not is_url(url):
        write_bytes_atomic(local_path(url), data)
        return
    fs, path = filesystem(url)
    with_retries(lambda: fs.pipe_file(path, data), url, "writing", policy)


def supports_create_exclusive(url: str) -> bool:
    """Whether `create_exclusive` is atomic where `url` lives: local disks, S3 (If-None-Match: *) and GCS
    (ifGenerationMatch=0). Other fsspec stores check and then write, which two writers can both pass.

    An S3-compatible store that ignores If-None-Match (older MinIO, Ceph) passes this test; `probe_create_exclusive`
    asks the store itself."""
    if not is_url(url):
        return True
    fs, _ = filesystem(url)
    return any(c.__name__ in _ATOMIC_CREATE for c in type(fs).__mro__)


def create_exclusive(url: str, data: bytes, policy: RetryPolicy | None = None) -> bool:
    """Create a file / object holding `data` only if nothing has that name: True if this call created it, False if
    it was there already. Atomic against other writers (see supports_create_exclusive; otherwise ObjectStoreError).

    A retried create whose first attempt did land (its answer lost) meets its own object: a refused create reads the
    object back and counts it as created when it holds `data`, so `data` must hold something unique to the caller
    (a random token)."""
    if not is_url(url):
        final = Path(local_path(url))
        tmp = temp_path(final)
        try:
            write_bytes_atomic(tmp, data)
            os.link(tmp, final)  # fails if `final` exists: the atomic create-if-absent of POSIX
            return True
        except FileExistsError:
            return False
        finally:
            tmp.unlink(missing_ok=True)
    if not supports_create_exclusive(url):
        raise ObjectStoreError(errno.ENOTSUP, "this store has no atomic create-if-absent (conditional write)", url)
    fs, path = filesystem(url)

    def once() -> bool:
        try:
            fs.pipe_file(path, data, mode="create")
            return True
        except FileExistsError:
            return False

    if with_retries(once, url, "creating (if absent)", policy):
        return True
    # Refused: another writer's object, or our own whose answer was lost and whose retry (ours, or the library's
    # own, which we cannot see) met it. Its bytes tell.
    return read_whole(url, policy) == data


def probe_create_exclusive(prefix: str, policy: RetryPolicy | None = None) -> bool:
    """Whether the store at `prefix` refuses a second create of one name (a probe object is made and removed)."""
    probe = f"{prefix.rstrip('/')}/.occflow-probe-{uuid.uuid4().hex}"
    try:
        first = create_exclusive(probe, b"1", policy)
        second = create_exclusive(probe, b"2", policy)
    except ObjectStoreError as e:
        if e.errno == errno.ENOTSUP:
            return False
        raise
    finally:
        delete([probe], policy)
    return first and not second


def replace_if_match(url: str, data: bytes, etag: str, policy: RetryPolicy | None = None) -> bool:
    """Overwrite an object with `data` only if it still has entity tag `etag` (S3 `If-Match`): True if this call
    replaced it, False if another writer changed (or removed) it first. ObjectStoreError(ENOTSUP) where the store
    cannot (local files, GCS through gcsfs, other fsspec stores): the caller falls back to delete + create.

    As with create_exclusive, a refusal reads the object back: our own bytes there mean a lost answer, so `data`
    must hold something unique to the caller."""
    if not is_url(url) or not any(c.__name__ == "S3FileSystem" for c in type(filesystem(url)[0]).__mro__):
        raise ObjectStoreError(errno.ENOTSUP, "this store has no conditional overwrite (If-Match)", url)
    fs, path = filesystem(url)

    def once() -> bool:
        try:
            fs.pipe_file(path, data, IfMatch=f'"{etag}"')
            return True
        except FileNotFoundError:
            return False
        except OSError as e:  # s3fs turns 412 PreconditionFailed into EINVAL
            if e.errno == errno.EINVAL and not isinstance(e, ObjectStoreError):
                return False
            raise

    if with_retries(once, url, "replacing (if unchanged)", policy):
        return True
    try:
        return read_whole(url, policy) == data
    except ObjectNotFoundError:
        return False


def delete(urls: list[str], policy: RetryPolicy | None = None) -> None:
    """Remove exactly these files / objects (never a prefix or what is under it); missing ones are no error."""
    for url in urls:
        if not is_url(url):
            Path(local_path(url)).unlink(missing_ok=True)
            continue
        fs, path = filesystem(url)

        def once(fs=fs, path=path) -> None:
            try:
                fs.rm_file(path)
            except FileNotFoundError:
                pass

        with_retries(once, url, "deleting", policy)
