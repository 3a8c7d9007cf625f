"""The job's input files: expanding patterns, task names, cheap fingerprints, and the kind (with a future or not)."""

from __future__ import annotations

import glob
import hashlib
import os
import re
import stat
from pathlib import Path

from .config import JobConfigError

_FINGERPRINT_BYTES = 1 << 20  # hashed at each end of an input file


def expand_inputs(patterns: tuple[str, ...]) -> list[Path]:
    """Absolute paths of the files named or matched by `patterns`, deduplicated and sorted; Argoverse 2 scenario
    directories (named, matched, or the scenario subdirectories of a named directory) count as files.

    Raises:
        JobConfigError: a named file does not exist or is not a file, or a glob matches no file.
    """
    from ..readers.av2 import is_scenario_dir
    from ..readers.av2_inputs import scenario_dirs_in

    files: set[Path] = set()
    for pattern in patterns:
        pattern = os.path.expanduser(pattern)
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
    return sorted(files)


def task_name(path: Path) -> str:
    """Deterministic task name of an input file: its file name (made filesystem-safe) and a short hash of its path."""
    path = Path(path).resolve()
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name).lstrip(".") or "input"
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:8]
    return f"{stem}-{digest}"


def input_fingerprint(path: str | os.PathLike) -> dict | None:
    """What tells a changed input file cheaply: size, mtime_ns and the SHA-256 of its first and last MiB.

    None if it cannot be read (its task then rejects the file, and a readable file later differs from None).
    """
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


def inputs_have_future(inputs: list[Path]) -> bool:
    """Whether the input files' scenes have a future (ground truth), from the first good record of each.

    Raises:
        JobConfigError: some files have a future and others are test-split files without one.
    """
    from occflow_data.readers.av2 import directory_has_future
    from occflow_data.readers.womd import file_has_future

    kinds: dict[bool, list[Path]] = {True: [], False: []}
    for p in inputs:
        kind = directory_has_future(p) if Path(p).is_dir() else file_has_future(p)
        if kind is not None:  # an unreadable first record: its task rejects it
            kinds[kind].append(p)
    if kinds[True] and kinds[False]:
        show = lambda ps: ", ".join(p.name for p in ps[:3]) + (" ..." if len(ps) > 3 else "")  # noqa: E731
        raise JobConfigError(
            f"the inputs mix files with a future ({len(kinds[True])}: {show(kinds[True])}) and test-split files "
            f"without one ({len(kinds[False])}: {show(kinds[False])}); a dataset has ground truth or not "
            "(has_ground_truth in metadata.json): rasterize them into separate --out directories")
    return not kinds[False]
