"""The job's input files (local paths or URLs): expanding patterns, task names, cheap fingerprints, and the kind
(with a future or not)."""

from __future__ import annotations

import glob
import hashlib
import os
import re
import stat
from pathlib import Path

from ..urls import ObjectStoreError, SecretInURLError, check_url, is_url, local_path
from .config import JobConfigError

_FINGERPRINT_BYTES = 1 << 20  # hashed at each end of an input file


def _expand_url(pattern: str) -> list[str]:
    """The objects a URL names or a URL glob matches; a missing, refused or unreachable one is a JobConfigError."""
    from ..urls import expand, has_magic

    try:
        check_url(pattern)
        found = expand(pattern)
    except SecretInURLError as e:
        raise JobConfigError(str(e)) from None
    except ObjectStoreError as e:
        raise JobConfigError(f"input {e.filename}: {e.strerror}") from None
    if not found and has_magic(pattern):
        raise JobConfigError(f"input pattern {pattern!r} matches no object")
    return found


def expand_inputs(patterns: tuple[str, ...]) -> list[Path | str]:
    """Absolute paths of the files, and URLs of the objects (s3://, gs://, any fsspec protocol), named or matched
    by `patterns`, deduplicated and sorted (URLs stay strings). Local Argoverse 2 scenario directories (named,
    matched, or the scenario subdirectories of a named directory) count as files.

    Raises:
        JobConfigError: a named file or object does not exist or is not a file, a glob matches nothing, a URL
            carries a secret, or an object store refuses (403) or cannot be reached.
    """
    from ..readers.av2 import is_scenario_dir
    from ..readers.av2_inputs import scenario_dirs_in

    files: set[Path | str] = set()
    for pattern in patterns:
        if is_url(pattern):
            files.update(_expand_url(pattern))
            continue
        pattern = os.path.expanduser(local_path(pattern))
        if glob.has_magic(pattern):
            matches = [Path(m) for m in glob.glob(pattern, recursive=True)
                       if Path(m).is_file() or is_scenario_dir(m)]
            if not matches:
                raise JobConfigError(f"input pattern {pattern!r} matches no file")
            files.update(m.resolve() for m in matches)
        else:
            p = Path(pattern)
            if not p.exists():
                raise JobConfigError(f"input file {pattern} does not exist")
            if p.is_dir() and scenario_dirs_in(p):
                files.update(d.resolve() for d in scenario_dirs_in(p))
                continue
            if p.is_dir():
                raise JobConfigError(f"input {pattern} is not a file (for a directory pass a glob, e.g. '{pattern}/*'; "
                                     "an Argoverse 2 scenario directory holds a scenario_*.parquet)")
            if not p.is_file():
                raise JobConfigError(f"input {pattern} is not a regular file (a FIFO, socket or device); give a file")
            files.add(p.resolve())
    return sorted(files, key=str)


def input_name(path: Path | str) -> str:
    """The file name of an input path or URL (for messages)."""
    from ..urls import basename

    return basename(str(path))


def task_name(path: Path | str) -> str:
    """Deterministic task name of an input file: its file name (made filesystem-safe) and a short hash of its path
    (of its URL for an object)."""
    if is_url(str(path)):
        name, key = input_name(path), str(path)
    else:
        path = Path(path).resolve()
        name, key = path.name, str(path)
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".") or "input"
    digest = hashlib.sha1(key.encode()).hexdigest()[:8]
    return f"{stem}-{digest}"


def input_fingerprint(path: str | os.PathLike) -> dict | None:
    """What tells a changed input file cheaply: size, mtime_ns and the SHA-256 of its first and last MiB; for an
    object (a URL), its size and ETag / generation (occflow_data.urls.fingerprint).

    None if it cannot be read (its task then rejects the file, and a readable file later differs from None); an
    object store that stays unreachable through the retries raises (the job stops; nothing is rejected).
    """
    if is_url(str(path)):
        from ..urls import ObjectAccessError, ObjectNotFoundError, fingerprint

        try:
            return fingerprint(str(path))
        except (ObjectNotFoundError, ObjectAccessError):
            return None
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # opening a FIFO would block
            return None
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            h = hashlib.sha256(f.read(_FINGERPRINT_BYTES))
            if st.st_size > _FINGERPRINT_BYTES:
                f.seek(max(_FINGERPRINT_BYTES, st.st_size - _FINGERPRINT_BYTES))
                h.update(f.read(_FINGERPRINT_BYTES))
    except OSError:
        return None
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256_head_tail": h.hexdigest()}


def changed_while_read(before: dict | None, after: dict | None) -> bool:
    """Whether an input changed between two fingerprints taken before and after reading it (local files: size or
    mtime; objects: size or ETag / generation). False when it was unreadable before."""
    if before is None:
        return False
    if after is None:
        return True
    keys = ("size", "mtime_ns") if "mtime_ns" in before else tuple(before)
    return any(before.get(k) != after.get(k) for k in keys)


def inputs_have_future(inputs: list[Path | str]) -> bool:
    """Whether the input files' scenes have a future (ground truth), from the first good record of each.

    Raises:
        JobConfigError: some files have a future and others are test-split files without one.
    """
    from occflow_data.readers.av2 import directory_has_future
    from occflow_data.readers.womd import file_has_future

    kinds: dict[bool, list[Path | str]] = {True: [], False: []}
    for p in inputs:
        kind = directory_has_future(p) if not is_url(str(p)) and Path(p).is_dir() else file_has_future(p)
        if kind is not None:  # an unreadable first record: its task rejects it
            kinds[kind].append(p)
    if kinds[True] and kinds[False]:
        show = lambda ps: ", ".join(input_name(p) for p in ps[:3]) + (" ..." if len(ps) > 3 else "")  # noqa: E731
        raise JobConfigError(
            f"the inputs mix files with a future ({len(kinds[True])}: {show(kinds[True])}) and test-split files "
            f"without one ({len(kinds[False])}: {show(kinds[False])}); a dataset has ground truth or not "
            "(has_ground_truth in metadata.json): rasterize them into separate --out directories")
    return not kinds[False]
