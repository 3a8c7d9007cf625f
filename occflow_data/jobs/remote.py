"""Writing a dataset to an object store (`--out s3://bucket/prefix`, gs://, any fsspec URL whose store can create
an object only if absent): the commit protocol of a store that has no rename, no fsync and no append.

Every object is written whole (urls.write_whole: one PUT, or a multipart upload that appears at its completion),
in an order that makes a dataset visibly incomplete until it is complete (docs/SCALE.md, "Writing to a bucket"):

1. Lock. The driver creates PREFIX/.rasterize.lock only if absent (S3 If-None-Match: *, GCS ifGenerationMatch=0)
   after probing that the store refuses a second create (older S3-compatible stores ignore the condition: such a
   store is refused, never trusted). The lock holds a random token, host, pid and a lease (OCCFLOW_LOCK_LEASE_S,
   default 300 s) that a driver thread renews every third of it. Held by another run whose lease has not expired
   (and whose pid lives, when it is this host's): refused, naming the holder. Expired, or its pid dead on this
   host (a killed driver): taken over with a conditional overwrite on the lock's ETag (S3 If-Match; elsewhere
   delete + create), so of two drivers racing to take it over one wins. Workers never take the lock: they check
   that it still holds their run's token before they clean up and before they commit.
2. The driver mirrors every object of the prefix but the shards into a local staging directory (resolved config,
   task parts, merged files: small) and runs the local planning, checks and merge there unchanged.
3. A task (on any worker, with no disk shared with the driver) removes the objects of its exact names that an
   earlier run left (shards/<task>-<k>.*, _parts/<task>.*), writes each shard with the local writer into its own
   temp directory and uploads its files whole as it completes (a zarr shard's group zarr.json last: a shard prefix
   without it is incomplete), then _parts/<task>.json, _parts/<task>.rejects.jsonl and _parts/<task>.parquet LAST:
   "this task is done". Local disk holds one shard at a time.
4. The driver makes the bucket equal to its staging directory after each step: metadata.json is deleted first
   whenever anything is to change (tasks to run, a merge that differs), changed objects uploaded, metadata.json
   uploaded LAST, after manifest.parquet, rejects.jsonl and checksums.json. A dataset is complete iff metadata.json
   exists; readers and validate require it.
5. The lock is deleted when the run ends (if it still holds this run's token).

A kill -9 anywhere leaves either a complete task or objects of an incomplete one (removed and redone by the next
run; shard encoding is deterministic, so the bytes are the same), and never a metadata.json beside files of
another state. A multipart upload cut by a kill stays invisible (abort such uploads with a bucket lifecycle rule).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import socket
import tempfile
import threading
import time
import uuid
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .. import urls
from ..parallel.lifetime import pid_alive
from ..dataset.names import LOCK_NAME, METADATA_NAME, PARTS_DIR, SHARDS_DIR
from .config import JobConfigError

log = logging.getLogger(__name__)

DEFAULT_LEASE_S = 300.0
_IO_THREADS = 16


def lease_seconds() -> float:
    """The writer lock's lease: OCCFLOW_LOCK_LEASE_S, default 300 s (a killed driver's lock expires after it)."""
    try:
        return max(1.0, float(os.environ.get("OCCFLOW_LOCK_LEASE_S", DEFAULT_LEASE_S)))
    except ValueError:
        return DEFAULT_LEASE_S


def join(prefix: str, rel: str) -> str:
    """The URL of `rel` (a '/' path) under a dataset prefix."""
    return f"{prefix.rstrip('/')}/{rel}"



class ObjectLock:
    """One rasterize run at a time on a dataset prefix: PREFIX/.rasterize.lock, created only if absent, leased.

    `acquire` (JobConfigError naming the holder when another live run holds it), `check` (JobConfigError once
    another run took it over), `release`; `token` identifies this run (tasks check it)."""

    def __init__(self, prefix: str, lease_s: float | None = None):
        self.prefix = prefix.rstrip("/")
        self.url = join(self.prefix, LOCK_NAME)
        self.token = uuid.uuid4().hex
        self.lease_s = lease_s or lease_seconds()
        self._lost = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = time.time()

    def _doc(self) -> bytes:
        now = time.time()
        return (json.dumps({"token": self.token, "host": socket.gethostname(), "pid": os.getpid(),
                            "started": _iso(self._started), "renewed": _iso(now),
                            "expires_unix": round(now + self.lease_s, 3)}, sort_keys=True) + "\n").encode()

    def _read(self) -> tuple[dict, str | None] | None:
        """(the lock's document, its etag), or None if there is no lock."""
        try:
            info = urls.stat(self.url)
            data = urls.read_whole(self.url)
        except urls.ObjectNotFoundError:
            return None
        try:
            doc = json.loads(data)
        except (ValueError, RecursionError):
            doc = {}
        return (doc if isinstance(doc, dict) else {}), info.etag

    def acquire(self) -> None:
        shown = urls.redact(self.prefix)
        if not urls.supports_create_exclusive(self.url) or not urls.probe_create_exclusive(self.prefix):
            raise JobConfigError(
                f"--out {shown}: this store does not refuse a second create of one object (no conditional write: "
                "If-None-Match / ifGenerationMatch), so two runs could not be kept apart there; write to a store "
                "that has it (AWS S3, GCS, a recent MinIO) or to a local directory")
        for _ in range(5):
            if urls.create_exclusive(self.url, self._doc()):
                return self._start()
            held = self._read()
            if held is None:
                continue  # released meanwhile: try again
            holder, etag = held
            if not _stale(holder):
                raise JobConfigError(
                    f"another rasterize run is writing {shown}: {_describe(holder)}; wait for it to end (if it was "
                    f"killed, its lease expires at {_iso(float(holder.get('expires_unix', 0)))})")
            log.warning("taking over %s from a run that ended without releasing it (%s)", urls.redact(self.url),
                        _describe(holder))
            if self._replace(etag):
                return self._start()
        raise JobConfigError(f"{urls.redact(self.url)} keeps changing: is another rasterize run starting?")

    def _replace(self, etag: str | None) -> bool:
        """Overwrite the lock we saw (etag) with ours: only one of several racing drivers wins."""
        data = self._doc()
        if etag is not None:
            try:
                return urls.replace_if_match(self.url, data, etag)
            except urls.ObjectStoreError as e:
                if e.errno != 95:  # ENOTSUP: fall back below
                    raise
        urls.delete([self.url])
        return urls.create_exclusive(self.url, data)

    def _start(self) -> None:
        self._thread = threading.Thread(target=self._renew_loop, name="rasterize-lock-lease", daemon=True)
        self._thread.start()

    def _renew_loop(self) -> None:
        while not self._stop.wait(self.lease_s / 3):
            try:
                if not self.renew():
                    return
            except Exception as e:  # a store fault: retried at the next round; the lease still has 2/3 left
                log.warning("renewing %s failed: %s", urls.redact(self.url), urls.redact(str(e)))

    def renew(self) -> bool:
        """Extend the lease; False (and the lock counts as lost) if another run holds it now."""
        held = self._read()
        if held is None or held[0].get("token") != self.token:
            self._lost.set()
            log.error("%s was taken over by another run (%s): this run stops writing", urls.redact(self.url),
                      _describe(held[0]) if held else "removed")
            return False
        if not self._replace(held[1]):
            self._lost.set()
            return False
        return True

    def check(self) -> None:
        """JobConfigError if another run took the lock over (this run must not write on)."""
        if self._lost.is_set():
            raise JobConfigError(f"{urls.redact(self.url)} was taken over by another run; this run stopped writing")

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._lost.is_set():
            return
        with contextlib.suppress(OSError):
            held = self._read()
            if held is not None and held[0].get("token") == self.token:
                urls.delete([self.url])

    def __enter__(self) -> ObjectLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))


def _describe(holder: dict) -> str:
    return (f"host {holder.get('host', '?')}, pid {holder.get('pid', '?')}, since {holder.get('started', '?')} "
            f"(lease renewed {holder.get('renewed', '?')})")


def _stale(holder: dict) -> bool:
    """A lock whose lease expired, or whose holder is a dead process of this host."""
    try:
        expires = float(holder.get("expires_unix", 0))
    except (TypeError, ValueError):
        expires = 0.0
    if expires < time.time():
        return True
    pid = holder.get("pid")
    return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not pid_alive(pid)


def check_token(prefix: str, token: str | None) -> None:
    """JobConfigError unless PREFIX's lock holds `token` (a task of a run that ended or lost its lock writes
    nothing more)."""
    if token is None:
        return
    url = join(prefix, LOCK_NAME)
    try:
        doc = json.loads(urls.read_whole(url))
    except urls.ObjectNotFoundError:
        doc = {}
    except (ValueError, RecursionError):
        doc = {}
    if not isinstance(doc, dict) or doc.get("token") != token:
        raise JobConfigError(f"{urls.redact(url)} no longer holds this task's run: the run has ended or another "
                             "took over; nothing more was written")


def is_shard_object(rel: str) -> bool:
    """Whether a path under the prefix is (part of) a shard: shards/<name>.tar or shards/<name>.zarr/...; the
    shards/ group's own zarr.json is not."""
    parts = rel.split("/")
    return parts[0] == SHARDS_DIR and (len(parts) > 2 or rel.endswith(".tar"))


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class BucketOutput:
    """A dataset prefix and its local mirror (every object but the shards) in `stage`, kept equal by `pull` and
    `push`."""

    def __init__(self, prefix: str, stage: Path, lock: ObjectLock | None = None):
        self.url = prefix.rstrip("/")
        self.stage = Path(stage)
        self.lock = lock
        self.shard_sizes: dict[str, int] = {}  # path under shards/ -> size
        self._pulled: dict[str, str] = {}  # rel -> sha256 of what the bucket holds (as last pulled / pushed)
        self.others: list[str] = []  # objects the prefix holds (other than the lock)

    def pull(self) -> None:
        """Refresh the mirror: one listing, then every object but the shards downloaded (in parallel)."""
        listing = urls.list_prefix(self.url)
        base = self.url + "/"
        rels = {}
        for info in listing:
            rel = info.url.split(base, 1)[-1] if info.url.startswith(base) else info.url.rsplit(self.url, 1)[-1]
            rels[rel.lstrip("/")] = info.size
        rels.pop(LOCK_NAME, None)
        for rel in list(rels):
            if rel.split("/")[-1].startswith(".occflow-probe-"):
                rels.pop(rel)
        self.others = sorted(rels)
        self.shard_sizes = {rel[len(SHARDS_DIR) + 1:]: size for rel, size in rels.items() if is_shard_object(rel)}
        wanted = sorted(rel for rel in rels if not is_shard_object(rel))
        with ThreadPoolExecutor(_IO_THREADS) as pool:
            blobs = dict(zip(wanted, pool.map(lambda rel: urls.read_whole(join(self.url, rel)), wanted)))
        for p in sorted(self.stage.rglob("*"), reverse=True):  # what the bucket no longer holds
            rel = p.relative_to(self.stage).as_posix()
            if p.is_file() and rel not in blobs:
                p.unlink()
        for rel, data in blobs.items():
            path = self.stage / rel
            if not path.is_file() or path.read_bytes() != data:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
        self._pulled = {rel: _digest(data) for rel, data in blobs.items()}

    def _staged(self) -> dict[str, Path]:
        return {p.relative_to(self.stage).as_posix(): p for p in sorted(self.stage.rglob("*")) if p.is_file()
                and not any(s.startswith(".") for s in p.relative_to(self.stage).parts)}

    def push(self) -> list[str]:
        """Make the bucket's objects (but the shards) equal to the mirror: metadata.json removed first when anything
        differs, the others written or removed, metadata.json written last. Returns the names written."""
        staged = self._staged()
        data = {rel: p.read_bytes() for rel, p in staged.items()}
        changed = [rel for rel in sorted(data) if self._pulled.get(rel) != _digest(data[rel])]
        removed = [rel for rel in sorted(self._pulled) if rel not in data]
        if not changed and not removed:
            return []
        if self.lock is not None:
            self.lock.check()
        if METADATA_NAME in self._pulled:  # the dataset is not complete until the last write
            urls.delete([join(self.url, METADATA_NAME)])
            self._pulled.pop(METADATA_NAME)
            if METADATA_NAME in data and METADATA_NAME not in changed:
                changed.append(METADATA_NAME)
        first = [rel for rel in changed if rel != METADATA_NAME]
        with ThreadPoolExecutor(_IO_THREADS) as pool:
            list(pool.map(lambda rel: urls.write_whole(join(self.url, rel), data[rel]), first))
        urls.delete([join(self.url, rel) for rel in removed if rel != METADATA_NAME])
        for rel in removed:
            self._pulled.pop(rel, None)
        for rel in first:
            self._pulled[rel] = _digest(data[rel])
        if METADATA_NAME in changed:
            if self.lock is not None:
                self.lock.check()
            urls.write_whole(join(self.url, METADATA_NAME), data[METADATA_NAME])  # last: the dataset is complete
            self._pulled[METADATA_NAME] = _digest(data[METADATA_NAME])
        return sorted(changed)


# --- the task side ------------------------------------------------------------------------------------------------

def clean_task_objects(prefix: str, name: str) -> None:
    """Remove the objects of task `name`'s exact names under a dataset prefix (shards and parts an earlier run
    left); never another name."""
    from .parts import _owned_by

    doomed = []
    for sub, name_prefix in ((SHARDS_DIR, f"{name}-"), (PARTS_DIR, f"{name}.")):
        base = join(prefix, sub)
        for info in urls.list_prefix(base, name_prefix=name_prefix):
            rel = info.url.split(base.rstrip("/") + "/", 1)[-1]
            if _owned_by(name, rel.split("/", 1)[0]):
                doomed.append(info.url)
    if doomed:
        log.info("%s: removing %d objects an unfinished run of task %s left", urls.redact(prefix), len(doomed), name)
        with ThreadPoolExecutor(_IO_THREADS) as pool:
            list(pool.map(lambda u: urls.delete([u]), doomed))


def shard_upload_order(shard: Path) -> list[Path]:
    """The files of a local shard in upload order: a tar alone; a zarr group's files with its zarr.json last."""
    if not shard.is_dir():
        return [shard]
    files = sorted(p for p in shard.rglob("*") if p.is_file())
    root = shard / "zarr.json"
    return [p for p in files if p != root] + ([root] if root in files else [])


def upload_shard(prefix: str, stage: Path, shard: Path) -> None:
    """Upload one complete local shard under `stage` to the prefix: every file whole, a zarr group's zarr.json after
    all its other files."""
    files = shard_upload_order(shard)
    upload_files(prefix, stage, files[:-1])
    upload_files(prefix, stage, files[-1:])


def upload_files(prefix: str, stage: Path, files: Iterable[Path], parallel: bool = True) -> None:
    """Upload local files of a staging directory whole to the same relative names under a prefix."""
    files = list(files)

    def put(p: Path) -> None:
        urls.write_whole(join(prefix, p.relative_to(stage).as_posix()), p.read_bytes())

    if parallel and len(files) > 1:
        with ThreadPoolExecutor(min(_IO_THREADS, len(files))) as pool:
            list(pool.map(put, files))
    else:
        for p in files:
            put(p)


@contextlib.contextmanager
def staging_dir() -> Iterator[Path]:
    """A private local temp directory (removed at the end, whatever happens)."""
    with tempfile.TemporaryDirectory(prefix="occflow-stage-") as d:
        yield Path(d)
