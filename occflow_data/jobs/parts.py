"""The job's files in a dataset directory: their names, which ones a task owns, task records and completeness.

    DIR/resolved_config.json          the job config this directory was written with
    DIR/shards/<task>-<k>.zarr|.tar   a task's shards
    DIR/_parts/<task>.json            the task record (input fingerprint, candidate ids, excluded records)
    DIR/_parts/<task>.rejects.jsonl   the task's rejected records
    DIR/_parts/<task>.parquet         the task's manifest rows, written last: "this task is done"
"""

from __future__ import annotations

import json
import logging
import os
import re
from pathlib import Path

from ..atomic import remove_path
from ..dataset.names import PARTS_DIR, SHARDS_DIR
from ..storage.formats import SHARD_SUFFIXES
from .config import JobConfigError

log = logging.getLogger(__name__)

SHARD_INDEX_DIGITS = 5
_PART_SUFFIXES = (".parquet", ".rejects.jsonl", ".json")


def shard_name(task: str, k: int, fmt: str) -> str:
    """File name of a task's k-th shard."""
    from occflow_data.storage import shard_suffix

    return f"{task}-{k:0{SHARD_INDEX_DIGITS}d}{shard_suffix(fmt)}"


def jsonl_bytes(rows: list[dict]) -> bytes:
    """One JSON object per line, keys sorted (deterministic bytes)."""
    return "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows).encode()


def read_jsonl(path: Path) -> list[dict]:
    """The objects of a JSON-lines file; JobConfigError naming the file and line for anything else."""
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (ValueError, RecursionError) as e:
            raise JobConfigError(f"{path}: line {n} is not a JSON object ({type(e).__name__}); remove the file to "
                                 "redo its task") from None
        if not isinstance(row, dict):
            raise JobConfigError(f"{path}: line {n} is not a JSON object; remove the file to redo its task")
        rows.append(row)
    return rows


def _owned_by(name: str, entry: str) -> bool:
    """Whether a file name in shards/ or _parts/ (final or temp) is one task `name` writes.

    Only its exact names: "<name>-<5 digits>.zarr|.tar" (shards), "<name>.parquet|.rejects.jsonl|.json" (parts),
    and the hidden temp names of those as occflow_data.atomic.temp_path makes them, ".<final>.tmp-<pid>-<8 hex>",
    and ".<final>.old-<8 hex>" (storage.shard). Task names end in "-<8 hex digits>", so these cannot be another
    task's; any other file (a user's notes, a backup copy, ".<final>.tmp-mine") is not the task's and is never
    removed.
    """
    finals = (rf"{re.escape(name)}-\d{{{SHARD_INDEX_DIGITS}}}(?:{'|'.join(map(re.escape, SHARD_SUFFIXES))})"
              rf"|{re.escape(name)}(?:{'|'.join(map(re.escape, _PART_SUFFIXES))})")
    temps = r"\.tmp-\d+-[0-9a-f]{8}|\.old-[0-9a-f]{8}"
    return re.fullmatch(rf"(?:{finals})|\.(?:{finals})(?:{temps})", entry) is not None


def clean_task_outputs(out_dir: Path, name: str, keep_complete_shards: bool = False) -> None:
    """Remove what task `name` left in `out_dir`: part files, temp files, and (unless kept) its complete shards."""
    for sub in (PARTS_DIR, SHARDS_DIR):
        d = out_dir / sub
        if not d.is_dir():
            continue
        for entry in os.listdir(d):
            if not _owned_by(name, entry):
                continue
            is_temp = entry.startswith(".")  # temp names (ours and storage's) are hidden files
            if keep_complete_shards and sub == SHARDS_DIR and not is_temp:
                continue
            remove_path(d / entry)


def _task_record_path(out_dir: Path, name: str) -> Path:
    return out_dir / PARTS_DIR / f"{name}.json"


def read_task_record(out_dir: Path, name: str) -> dict | None:
    """The task record of `name` (fingerprint, candidates, excluded, settings), or None if missing or unreadable
    (then the task is redone)."""
    try:
        record = json.loads(_task_record_path(out_dir, name).read_text())
    except (OSError, ValueError, RecursionError):
        return None
    return record if isinstance(record, dict) else None


def _part_shard_files(out_dir: Path, name: str) -> list[tuple[str, int]] | None:
    """(path under shards/, size) of every shard file a task's manifest part lists; None if the part is missing."""
    import pyarrow.parquet as pq

    part = out_dir / PARTS_DIR / f"{name}.parquet"
    if not part.is_file() or not (out_dir / PARTS_DIR / f"{name}.rejects.jsonl").is_file():
        return None
    try:
        table = pq.read_table(part)
        listed = set(table.column("shard_files").to_pylist()) if table.num_rows else set()
        return sorted({(rel, int(size)) for doc in listed for rel, size, _crc in json.loads(doc)})
    except Exception as e:  # parts are written atomically: unreadable means damaged, so redo the task
        log.warning("manifest part %s is unreadable (%s); redoing its task", part, e)
        return None


_UNSET = object()


def task_is_complete(out_dir: Path, name: str, fingerprint: dict | None | object = _UNSET,
                     settings: dict | None = None, shard_sizes: dict[str, int] | None = None) -> bool:
    """Complete: the task record and both part files exist, every shard file the manifest part lists is present with
    its size, (when `fingerprint` is given) the input file still has the fingerprint the record holds, and (when
    `settings` are given) the record was written with them (a record of an older version, without settings, is not
    complete: its task is redone).

    `shard_sizes` (path under shards/ -> size, from one listing of a bucket) stands for out_dir/shards/ when the
    shards are in an object store and out_dir is the local mirror of its other objects (jobs.remote)."""
    record = read_task_record(out_dir, name)
    if record is None or (fingerprint is not _UNSET and record.get("fingerprint") != fingerprint):
        return False
    if settings is not None and record.get("settings") != settings:
        return False
    files = _part_shard_files(out_dir, name)
    if files is None:
        return False
    if shard_sizes is not None:
        return all(shard_sizes.get(rel) == size for rel, size in files)
    for rel, size in files:
        path = out_dir / SHARDS_DIR / rel
        if not path.is_file() or path.stat().st_size != size:
            return False
    return True


def required_exclusions(out_dir: Path, inputs: list[Path], names: list[str]) -> dict[str, tuple]:
    """Per task, the (record, path, record there) its file must reject because an earlier file keeps that id.

    From the task records present (a task without one adds no ids); the first occurrence in (input file path,
    record) order is kept.
    """
    first: dict[str, tuple[str, int]] = {}
    out: dict[str, tuple] = {}
    for path, name in zip(inputs, names):
        record = read_task_record(out_dir, name) or {}
        mine = []
        for rec, sid in record.get("candidates", []):
            if sid in first:
                mine.append((int(rec), *first[sid]))
            else:
                first[sid] = (str(path), int(rec))
        out[name] = tuple(sorted(mine))
    return out


def _recorded_exclusions(out_dir: Path, name: str) -> tuple:
    record = read_task_record(out_dir, name) or {}
    return tuple(sorted((int(r), str(p), int(f)) for r, p, f in record.get("excluded", [])))
