"""Rasterize WOMD record files into a shard dataset: job config, the per-file task, and the resumable driver.

Output directory layout (one task per input file; a task owns its shards):

    DIR/resolved_config.json          the job config this directory was written with (flags merged over --config)
    DIR/shards/<task>-<k>.zarr|.tar   samples k*K .. k*K+K-1 of the task's input file (K = samples_per_shard)
    DIR/_parts/<task>.json            the task record: its input's fingerprint (size, mtime_ns, SHA-256 of the first
                                      and last MiB) and the scenario ids it holds, for duplicates across files
    DIR/_parts/<task>.rejects.jsonl   the task's rejected records, written atomically when the task completes
    DIR/_parts/<task>.parquet         the task's manifest rows, written atomically last: "this task is done"
    DIR/rejects.jsonl, DIR/metadata.json, DIR/manifest.parquet   merged by the driver once every task is done

A dataset holds samples of one kind: with ground truth (training, validation records) or inputs only (test-split
records, which have no future); metadata.json's `has_ground_truth` and the manifest column of the same name say
which. The driver reads the first record of every input file to tell, and refuses inputs that mix the two; a
record of the other kind inside a file is rejected. Scenes longer than 91 steps (training_20s) are rejected unless
`window_stride` cuts them into 91-step windows (occflow_data.scenario.steps).

A rerun skips tasks whose part files and shards are present and whose input still has the recorded fingerprint;
any other task is redone from scratch after removing what it left behind (temp files of a killed run, shards of an
unfinished task; never a file it did not write). Shard encoding is deterministic, so a resumed run gives the same
bytes as an uninterrupted one.

Duplicate scenario ids: the first occurrence in (input file path, record) order is kept and every later one is
rejected naming it, whatever the number of workers. A task rejects repeats within its file; a repeat of an id kept
by an earlier file is found by the driver from the task records once every task is done, and the later file's task
is redone with those records excluded (rare: it only happens when a scene is given twice).
A job that ends with no sample at all writes no dataset (only rejects.jsonl) and fails.
"""

from __future__ import annotations

import dataclasses
import fcntl
import glob
import hashlib
import itertools
import json
import logging
import os
import re
import shutil
import stat
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from occflow_data import errors
from occflow_data.raster.config import RasterConfig
from occflow_data.schema import GT_CLASSES, GRID_PRESETS
from occflow_data.schema.ids import id_for_log

from .executors import EXECUTORS, make_executor
from .progress import JobProgress, QueueReporter

log = logging.getLogger(__name__)

RESOLVED_CONFIG = "resolved_config.json"
SHARDS_DIR = "shards"
PARTS_DIR = "_parts"
REJECTS = "rejects.jsonl"
MANIFEST = "manifest.parquet"
METADATA = "metadata.json"
LOCK = ".rasterize.lock"
SHARD_INDEX_DIGITS = 5
_TMP_MARK = ".tmp-"
_PART_SUFFIXES = (".parquet", ".rejects.jsonl", ".json")
_SHARD_SUFFIXES = (".zarr", ".tar")
_FINGERPRINT_BYTES = 1 << 20  # hashed at each end of an input file


class JobConfigError(ValueError):
    """The job cannot start as configured: missing inputs, bad options, or an output dir written differently."""


class EmptyDatasetError(errors.OccflowError):
    """Every record of the job's inputs was rejected (or there were none): there is no dataset to write."""


# --------------------------------------------------------------------------------------------------------------------
# Job config


@dataclass(frozen=True)
class RasterizeJobConfig:
    """Everything `rasterize_dataset` needs.

    Fields:
        inputs: input files or glob patterns (either WOMD record format, detected per file).
        out: output dataset directory.
        format: shard format, one of occflow_data.storage.FORMATS ("zarr", "webdataset").
        grid: input grid preset name ("paper", "challenge").
        workers: worker processes (local) or CPUs of a local Ray instance (ray without address).
        executor: "local" or "ray".
        address: Ray head "HOST:PORT" to connect to (ray executor only).
        strict: stop at the first bad record instead of rejecting it and going on.
        samples_per_shard: a task starts a new shard every this many samples.
        raster: the rasterizer's options (ground-truth classes, line widths, ...).
        progress: show a progress bar.
        window_stride: 0 = reject scenes longer than 91 steps; N >= 1 = rasterize each as the 91-step windows
            starting at steps 0, N, 2N, ... (occflow_data.scenario.steps.windows: window steps start..start+9 are
            history, start+10 the current step, start+11..start+90 the future; sample id "<id>-w<start:03d>").
    """

    inputs: tuple[str, ...]
    out: str
    format: str = "zarr"
    grid: str = "paper"
    workers: int = 1
    executor: str = "local"
    address: str | None = None
    strict: bool = False
    samples_per_shard: int = 32
    raster: RasterConfig = field(default_factory=RasterConfig)
    progress: bool = True
    window_stride: int = 0

    def __post_init__(self) -> None:
        from occflow_data.storage import FORMATS

        object.__setattr__(self, "inputs", tuple(str(p) for p in self.inputs))
        object.__setattr__(self, "out", str(self.out))
        if not self.inputs:
            raise JobConfigError("no INPUT files given")
        if self.format not in FORMATS:
            raise JobConfigError(f"unknown format {self.format!r}; choose one of {FORMATS}")
        if self.grid not in GRID_PRESETS:
            raise JobConfigError(f"unknown grid preset {self.grid!r}; choose one of {tuple(GRID_PRESETS)}")
        if self.executor not in EXECUTORS:
            raise JobConfigError(f"unknown executor {self.executor!r}; choose one of {EXECUTORS}")
        if self.address is not None and self.executor != "ray":
            raise JobConfigError(f"address {self.address!r} is only used by the ray executor (executor={self.executor!r})")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise JobConfigError(f"workers must be an integer >= 1, got {self.workers!r}")
        if not isinstance(self.samples_per_shard, int) or self.samples_per_shard < 1:
            raise JobConfigError(f"samples_per_shard must be an integer >= 1, got {self.samples_per_shard!r}")
        if not isinstance(self.window_stride, int) or isinstance(self.window_stride, bool) or self.window_stride < 0:
            raise JobConfigError(f"window_stride must be an integer >= 0 (0: no windows), got {self.window_stride!r}")
        if not isinstance(self.raster, RasterConfig):
            raise JobConfigError(f"raster must be a RasterConfig, got {type(self.raster).__name__}")
        bad = [c for c in self.raster.gt_classes if c not in GT_CLASSES]
        if bad or not self.raster.gt_classes:
            raise JobConfigError(f"unknown ground-truth classes {bad or '(none given)'}; choose from {GT_CLASSES}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "RasterizeJobConfig":
        """Build from a JSON-like dict (as written to resolved_config.json); unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise JobConfigError(f"unknown job config keys {unknown}; valid keys are {sorted(names)}")
        d = dict(d)
        if "raster" in d:
            d["raster"] = raster_config_from_dict(d["raster"])
        if isinstance(d.get("inputs"), str):
            d["inputs"] = (d["inputs"],)
        try:
            return cls(**d)
        except TypeError as e:
            raise JobConfigError(f"bad job config: {e}") from None

    @classmethod
    def from_json_file(cls, path: str | os.PathLike, **overrides: Any) -> "RasterizeJobConfig":
        """Read a JSON config file; `overrides` (e.g. command-line flags that were given) replace its values."""
        if not Path(path).is_file():  # a FIFO would block the read
            raise JobConfigError(f"config file {path} is not a regular file")
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise JobConfigError(f"cannot read config file {path}: {e}") from None
        if not isinstance(d, dict):
            raise JobConfigError(f"config file {path} must hold a JSON object, got {type(d).__name__}")
        return cls.from_dict({**d, **overrides})

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form; from_dict(to_dict()) == self."""
        d = dataclasses.asdict(self)
        d["inputs"] = list(self.inputs)
        d["raster"] = self.raster.to_metadata()
        return d

    def output_settings(self) -> dict[str, Any]:
        """The options that decide the bytes written: a directory is only ever extended with the same ones."""
        return {
            "format": self.format,
            "grid": self.grid,
            "samples_per_shard": self.samples_per_shard,
            "raster": self.raster.to_metadata(),
            "window_stride": self.window_stride,
        }


def raster_config_from_dict(d: Mapping[str, Any] | RasterConfig) -> RasterConfig:
    """RasterConfig from a JSON-like dict; unknown keys are an error."""
    if isinstance(d, RasterConfig):
        return d
    if not isinstance(d, Mapping):
        raise JobConfigError(f"raster config must be an object, got {type(d).__name__}")
    names = {f.name for f in dataclasses.fields(RasterConfig)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise JobConfigError(f"unknown raster config keys {unknown}; valid keys are {sorted(names)}")
    d = dict(d)
    if "gt_classes" in d:
        gt = d["gt_classes"]
        d["gt_classes"] = tuple(gt.split(",")) if isinstance(gt, str) else tuple(gt)
    return RasterConfig(**d)


# --------------------------------------------------------------------------------------------------------------------
# Inputs and task names


def expand_inputs(patterns: tuple[str, ...]) -> list[Path]:
    """Absolute paths of the files named or matched by `patterns`, deduplicated and sorted.

    Raises:
        JobConfigError: a named file does not exist or is not a file, or a glob matches no file.
    """
    files: set[Path] = set()
    for pattern in patterns:
        pattern = os.path.expanduser(pattern)
        if glob.has_magic(pattern):
            matches = [Path(m) for m in glob.glob(pattern, recursive=True) if Path(m).is_file()]
            if not matches:
                raise JobConfigError(f"input pattern {pattern!r} matches no file")
            files.update(m.resolve() for m in matches)
        else:
            p = Path(pattern)
            if not p.exists():
                raise JobConfigError(f"input file {pattern} does not exist")
            if p.is_dir():
                raise JobConfigError(f"input {pattern} is not a file (for a directory pass a glob, e.g. '{pattern}/*')")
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


def shard_name(task: str, k: int, fmt: str) -> str:
    """File name of a task's k-th shard."""
    from occflow_data.storage import shard_suffix

    return f"{task}-{k:0{SHARD_INDEX_DIGITS}d}{shard_suffix(fmt)}"


# --------------------------------------------------------------------------------------------------------------------
# Atomic files


def _tmp_path(final: Path) -> Path:
    return final.with_name(f".{final.name}{_TMP_MARK}{os.getpid()}")


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write `data` to a temp name beside `path`, fsync, and rename it to `path`."""
    tmp = _tmp_path(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:  # a full or read-only disk: leave nothing half-written behind
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise _naming(e, path) from e
        raise


def _naming(e: OSError, path: Path) -> OSError:
    """`e` with `path` as its file name if it has none (a failed write names no file)."""
    return e if e.filename is not None or e.errno is None else OSError(e.errno, f"{e.strerror} (writing)", str(path))


def jsonl_bytes(rows: list[dict]) -> bytes:
    """One JSON object per line, keys sorted (deterministic bytes)."""
    return "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows).encode()


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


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


# --------------------------------------------------------------------------------------------------------------------
# The task: one input file -> shards + part files


@dataclass(frozen=True)
class RasterizeTask:
    """One input file's work; plain and picklable so any executor can ship it.

    Fields:
        name: task name (prefix of its shard names and part files).
        input_path: absolute path of the WOMD record file.
        out_dir: the dataset directory.
        format, grid, raster, samples_per_shard, strict, window_stride: as in RasterizeJobConfig.
        dataset_meta: the dataset metadata handed to write_shard (its has_ground_truth: the kind of every sample).
        reporter: called with the running number of scenes read, or None.
        exclude: (record, path, record there) of the records whose scenario id an earlier input file holds
            (rejected as duplicates of that one, see the module docstring).
    """

    name: str
    input_path: str
    out_dir: str
    format: str
    grid: str
    raster: RasterConfig
    samples_per_shard: int
    strict: bool
    dataset_meta: dict = field(compare=False)
    reporter: QueueReporter | None = field(default=None, compare=False)
    window_stride: int = 0
    exclude: tuple[tuple[int, str, int], ...] = ()


@dataclass(frozen=True)
class TaskResult:
    """What a task sends back (small: no arrays).

    Fields:
        task, input_path: which task.
        num_scenes: records read (rasterized + rejected).
        num_samples: samples written.
        rejects: rejected records (dicts of file, record, offset, reason, error type, task).
        shards: shard file names written, in order.
        failure: in strict mode, the first bad record (as a reject dict); the task stopped there.
        seconds: wall time of the task.
    """

    task: str
    input_path: str
    num_scenes: int
    num_samples: int
    rejects: tuple[dict, ...]
    shards: tuple[str, ...]
    failure: dict | None
    seconds: float


def _reject_row(err: errors.OccflowError, task: str, input_path: str, scenario_id: str | None = None) -> dict:
    row = err.to_dict()
    if row.get("path") is None:
        row["path"] = input_path
    row["task"] = task
    row["scenario_id"] = scenario_id
    return row


def _owned_by(name: str, entry: str) -> bool:
    """Whether a file name in shards/ or _parts/ (final or temp) is one task `name` writes.

    Only its exact names: "<name>-<5 digits>.zarr|.tar" (shards), "<name>.parquet|.rejects.jsonl|.json" (parts),
    and the hidden temp names ".<one of those>.tmp-<id>" / ".old-<id>" (storage and this module). Task names end
    in "-<8 hex digits>", so these cannot be another task's; any other file (a user's notes, a backup copy) is not
    the task's and is never removed.
    """
    finals = (rf"{re.escape(name)}-\d{{{SHARD_INDEX_DIGITS}}}(?:{'|'.join(map(re.escape, _SHARD_SUFFIXES))})"
              rf"|{re.escape(name)}(?:{'|'.join(map(re.escape, _PART_SUFFIXES))})")
    return re.fullmatch(rf"(?:{finals})|\.(?:{finals})\.(?:tmp|old)-[A-Za-z0-9_-]+", entry) is not None


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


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
            _remove(d / entry)


def _scenes(scenarios: Iterator, stride: int) -> Iterator[tuple[Any, int | None]]:
    """(scene, window start or None) of every scenario: a scene longer than 91 steps as its windows when stride."""
    from occflow_data.schema.grids import NUM_STEPS
    from occflow_data.scenario.steps import windows

    for scenario in scenarios:
        if stride and scenario.num_steps > NUM_STEPS:
            for start, window in windows(scenario, stride):
                yield window, start
        else:
            yield scenario, None


def _check_kind(scenario, with_gt: bool) -> None:
    """Reject a scene of the other kind than the dataset's (one with a future among test-split scenes, or not)."""
    from occflow_data.scenario.steps import has_future

    if has_future(scenario) == with_gt:
        return
    src = scenario.source
    kind = "has a future (training/validation layout)" if not with_gt else "has no future (test-split layout)"
    other = "inputs only (test split)" if not with_gt else "ground truth"
    raise errors.ScenarioValidationError(
        f"scenario {scenario.scenario_id!r} {kind}, but this dataset holds {other}: a dataset holds one kind; "
        "rasterize test-split files into their own --out", src.path if src else None, src.record if src else None,
        src.offset if src else None)


def _task_record_path(out_dir: Path, name: str) -> Path:
    return out_dir / PARTS_DIR / f"{name}.json"


def read_task_record(out_dir: Path, name: str) -> dict | None:
    """The task record of `name` (fingerprint, candidates, excluded), or None if missing or unreadable."""
    try:
        record = json.loads(_task_record_path(out_dir, name).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def run_task(task: RasterizeTask) -> TaskResult:
    """Rasterize one input file into its shards, then write its part files (atomically, the manifest part last)."""
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.raster.scratch import reuse_freed_memory
    from occflow_data.readers.womd import iter_scenarios
    from occflow_data.scenario.validate import validate_scenario
    from occflow_data.schema import get_grid
    from occflow_data.storage import write_manifest, write_shard

    reuse_freed_memory()  # per-sample temporaries reuse freed memory instead of fresh pages (PERF)
    t0 = time.monotonic()
    out_dir = Path(task.out_dir)
    shards_dir, parts_dir = out_dir / SHARDS_DIR, out_dir / PARTS_DIR
    shards_dir.mkdir(parents=True, exist_ok=True)
    parts_dir.mkdir(parents=True, exist_ok=True)
    clean_task_outputs(out_dir, task.name)
    grid = get_grid(task.grid)
    fingerprint = input_fingerprint(task.input_path)  # before reading: a change from now on redoes the task
    excluded = {record: (path, first) for record, path, first in task.exclude}

    rejects: list[dict] = []
    candidates: list[tuple[int, str]] = []  # (record, id) of the first record of each id that validated
    first_record: dict[str, int] = {}
    num_samples = 0

    def report() -> None:
        if task.reporter is not None:
            task.reporter(num_samples + len(rejects))

    def on_reader_error(err: errors.OccflowError) -> None:
        rejects.append(_reject_row(err, task.name, task.input_path))
        report()

    def duplicate(scenario) -> errors.DuplicateScenarioError | None:
        """None for the first record of its id; else the error naming the first (of this file or an earlier one).

        Called for the records that validated and rasterized: only those are candidates to keep.
        """
        sid, src = scenario.scenario_id, scenario.source
        if sid in first_record:
            where = f"record {first_record[sid]} of this file"
        else:
            first_record[sid] = src.record
            candidates.append((src.record, sid))
            if src.record not in excluded:
                return None
            path, first = excluded[src.record]
            where = f"{path}, record {first} (an earlier input file)"
        return errors.DuplicateScenarioError(
            f"scenario {id_for_log(sid)} is given again: the first, kept, is {where}",
            task.input_path, src.record, src.offset)

    def samples() -> Iterator[tuple[dict, dict]]:
        nonlocal num_samples
        scenarios = iter_scenarios(task.input_path, on_error=None if task.strict else on_reader_error, validate=False)
        for scenario, window_start in _scenes(scenarios, task.window_stride):
            src = scenario.source
            try:
                validate_scenario(scenario)
                _check_kind(scenario, bool(task.dataset_meta.get("has_ground_truth", True)))
                # compact layers in reused buffers: write_shard encodes each before the next is drawn
                sample = rasterize_compact(scenario, grid, task.raster, reuse=True)
                dup = duplicate(scenario)
                if dup is not None:
                    raise dup
            except errors.OccflowError as err:
                if err.path is None:  # name the file and record even if the raiser did not
                    err = type(err)(err.reason, task.input_path, src.record if src else None, src.offset if src else None)
                if task.strict:
                    raise err
                rejects.append(_reject_row(err, task.name, task.input_path, scenario.scenario_id))
                report()
                continue
            except Exception as e:  # a bug, not bad input: fail the job, saying where
                raise RuntimeError(
                    f"{task.input_path}, record {src.record}: rasterizing scenario "
                    f"{id_for_log(scenario.scenario_id)} failed: {e!r}"
                ) from e
            extra = {
                "source_file": task.input_path,
                "source_record": int(src.record),
                "source_offset": int(src.offset),
            }
            if window_start is not None:
                extra["window_start"] = window_start
            yield sample, extra
            num_samples += 1
            report()

    rows: list[dict] = []
    shards: list[str] = []
    stream = samples()
    try:
        for k in itertools.count():
            first = next(stream, None)
            if first is None:
                break
            chunk = itertools.chain([first], itertools.islice(stream, task.samples_per_shard - 1))
            name = shard_name(task.name, k, task.format)
            try:
                rows.extend(write_shard(task.format, shards_dir / name, chunk, task.dataset_meta))
            except OSError as e:  # reading the input names its file (readers), so this is the write
                raise _naming(e, shards_dir / name) from e
            shards.append(name)
    except errors.OccflowError as err:
        if not task.strict:  # bad input was rejected above, so this is a fault of the output side: fail the job
            raise
        # strict mode: stop at the first bad record, keeping the complete shards
        failure = _reject_row(err, task.name, task.input_path)
        clean_task_outputs(out_dir, task.name, keep_complete_shards=True)
        return TaskResult(task.name, task.input_path, num_samples + len(rejects) + 1, num_samples,
                          tuple(rejects), tuple(shards), failure, time.monotonic() - t0)

    now = input_fingerprint(task.input_path)
    if fingerprint is not None and (now is None or now["size"] != fingerprint["size"]
                                    or now["mtime_ns"] != fingerprint["mtime_ns"]):
        clean_task_outputs(out_dir, task.name)
        raise errors.RecordFormatError("the input file changed while it was read; run again to read it anew",
                                       task.input_path)
    record = {"input": task.input_path, "fingerprint": fingerprint, "candidates": sorted(candidates),
              "excluded": sorted([r, p, f] for r, (p, f) in excluded.items())}
    write_bytes_atomic(_task_record_path(out_dir, task.name), (json.dumps(record, sort_keys=True) + "\n").encode())
    write_bytes_atomic(parts_dir / f"{task.name}.rejects.jsonl", jsonl_bytes(rejects))
    write_manifest(parts_dir, rows, filename=f"{task.name}.parquet")  # atomic; last, it marks the task done
    return TaskResult(task.name, task.input_path, num_samples + len(rejects), num_samples, tuple(rejects),
                      tuple(shards), None, time.monotonic() - t0)


# --------------------------------------------------------------------------------------------------------------------
# The driver


@dataclass(frozen=True)
class JobResult:
    """Summary of a rasterize_dataset run.

    Fields:
        out_dir: the dataset directory.
        num_tasks: input files of the job; tasks_run / tasks_skipped: redone now / already complete.
        num_scenes: records read in this run.
        num_samples, num_rejects, num_shards: totals of the whole dataset.
        seconds: wall time of this run.
    """

    out_dir: Path
    num_tasks: int
    tasks_run: int
    tasks_skipped: int
    num_scenes: int
    num_samples: int
    num_rejects: int
    num_shards: int
    seconds: float

    @property
    def scenes_per_second(self) -> float:
        return self.num_scenes / self.seconds if self.seconds > 0 else 0.0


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


def task_is_complete(out_dir: Path, name: str, fingerprint: dict | None | object = _UNSET) -> bool:
    """Complete: the task record and both part files exist, every shard file the manifest part lists is present with
    its size, and (when `fingerprint` is given) the input file still has the fingerprint the record holds."""
    record = read_task_record(out_dir, name)
    if record is None or (fingerprint is not _UNSET and record.get("fingerprint") != fingerprint):
        return False
    files = _part_shard_files(out_dir, name)
    if files is None:
        return False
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


def _check_output_dir(out_dir: Path, config: RasterizeJobConfig, task_names: set[str]) -> None:
    """Refuse to extend a directory written with other output settings, by another tool, or from other inputs."""
    resolved = out_dir / RESOLVED_CONFIG
    if resolved.is_file():
        try:
            old = RasterizeJobConfig.from_dict(json.loads(resolved.read_text())["config"])
        except (KeyError, ValueError, TypeError) as e:
            raise JobConfigError(f"{resolved} is unreadable ({e}); use another --out or remove it") from None
        new_s, old_s = config.output_settings(), old.output_settings()
        diff = [f"{k}: {old_s[k]!r} there, {new_s[k]!r} now" for k in new_s if new_s[k] != old_s[k]]
        if diff:
            raise JobConfigError(
                f"{out_dir} was rasterized with other settings ({'; '.join(diff)}); "
                "use another --out directory or remove this one"
            )
    elif any(e.name != LOCK for e in out_dir.iterdir()):
        raise JobConfigError(f"{out_dir} is not empty and holds no {RESOLVED_CONFIG}: not a rasterize output directory")
    parts = out_dir / PARTS_DIR
    if parts.is_dir():
        stale = sorted(e[: -len(".parquet")] for e in os.listdir(parts)
                       if e.endswith(".parquet") and not e.startswith(".") and e[: -len(".parquet")] not in task_names)
        if stale:
            raise JobConfigError(
                f"{out_dir} holds outputs of input files not given in this run (tasks {stale[:5]}"
                f"{' ...' if len(stale) > 5 else ''}); pass all of its inputs again, or use another --out"
            )


def _write_resolved_config(out_dir: Path, config: RasterizeJobConfig, inputs: list[Path]) -> None:
    """DIR/resolved_config.json: the config (paths made absolute) and the input files with their task names."""
    patterns = tuple(os.path.abspath(os.path.expanduser(p)) for p in config.inputs)
    config = dataclasses.replace(config, inputs=patterns, out=str(out_dir))
    doc = {
        "config": config.to_dict(),
        "inputs": [{"path": str(p), "task": task_name(p)} for p in inputs],
    }
    data = (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode()
    path = out_dir / RESOLVED_CONFIG
    if not path.is_file() or path.read_bytes() != data:
        write_bytes_atomic(path, data)


def inputs_have_future(inputs: list[Path]) -> bool:
    """Whether the input files' scenes have a future (ground truth), from the first good record of each.

    Raises:
        JobConfigError: some files have a future and others are test-split files without one.
    """
    from occflow_data.readers.womd import file_has_future

    kinds: dict[bool, list[Path]] = {True: [], False: []}
    for p in inputs:
        kind = file_has_future(p)
        if kind is not None:  # an unreadable first record: its task rejects it
            kinds[kind].append(p)
    if kinds[True] and kinds[False]:
        show = lambda ps: ", ".join(p.name for p in ps[:3]) + (" ..." if len(ps) > 3 else "")  # noqa: E731
        raise JobConfigError(
            f"the inputs mix files with a future ({len(kinds[True])}: {show(kinds[True])}) and test-split files "
            f"without one ({len(kinds[False])}: {show(kinds[False])}); a dataset has ground truth or not "
            "(has_ground_truth in metadata.json): rasterize them into separate --out directories")
    return not kinds[False]


def _dataset_meta(config: RasterizeJobConfig, ground_truth: bool = True) -> dict:
    """The dataset metadata without counts (shards record it, so it must not depend on what else is in DIR)."""
    from occflow_data.raster.sample import raster_metadata
    from occflow_data.schema import get_grid
    from occflow_data.storage import dataset_metadata

    grid = get_grid(config.grid)
    raster_meta = {k: v for k, v in raster_metadata(grid, config.raster, ground_truth).items()
                   if k not in ("grid", "raster_config")}
    meta = dataset_metadata(config.format, grid, config.raster.to_metadata(), **raster_meta)
    meta.pop("counts", None)
    return json.loads(json.dumps(meta))  # JSON types only, so it compares equal to what metadata.json reads back


def _merge(out_dir: Path, names: list[str], dataset_meta: dict) -> tuple[int, int, int]:
    """Merge the task parts into manifest.parquet, rejects.jsonl and metadata.json; rewrite only what changed."""
    import pyarrow.parquet as pq

    from occflow_data.storage import (
        read_dataset_metadata,
        read_manifest,
        write_dataset_checksums,
        write_dataset_metadata,
        write_manifest,
    )

    rows: list[dict] = []
    rejects: list[dict] = []
    for name in names:
        rows.extend(pq.read_table(out_dir / PARTS_DIR / f"{name}.parquet").to_pylist())
        rejects.extend(read_jsonl(out_dir / PARTS_DIR / f"{name}.rejects.jsonl"))
    rows.sort(key=lambda r: (Path(r["shard"]).name, r["index_in_shard"]))
    first_seen: dict[str, dict] = {}
    for r in rows:  # the tasks reject repeats (required_exclusions), so this is a bug if it ever happens
        if (prev := first_seen.setdefault(r["scenario_id"], r)) is not r:
            raise RuntimeError(f"scenario {id_for_log(r['scenario_id'])} is kept twice: {prev['source_file']} record "
                               f"{prev['source_record']} and {r['source_file']} record {r['source_record']}")
    num_shards = len({r["shard"] for r in rows})
    meta = {
        **dataset_meta,
        "counts": {
            "samples": len(rows),
            "shards": num_shards,
            "rejects": len(rejects),
            "input_files": len(names),
        },
    }

    data = jsonl_bytes(rejects)
    rej_path = out_dir / REJECTS
    if not rej_path.is_file() or rej_path.read_bytes() != data:
        write_bytes_atomic(rej_path, data)
    if not rows:  # nothing to describe: no dataset (the caller fails the job)
        for final in (MANIFEST, METADATA):
            (out_dir / final).unlink(missing_ok=True)
        return 0, len(rejects), 0
    try:
        old_meta = read_dataset_metadata(out_dir)
    except (errors.OccflowError, OSError, ValueError):
        old_meta = None
    if old_meta is None or any(old_meta.get(k) != v for k, v in meta.items()):
        write_dataset_metadata(out_dir, meta)
    try:
        same = read_manifest(out_dir).to_pylist() == rows
    except (errors.OccflowError, OSError, ValueError):
        same = False
    if not same:
        write_manifest(out_dir, rows)
    write_dataset_checksums(out_dir)  # last: every file of the directory as merged
    return len(rows), len(rejects), num_shards


def _reraise_failure(failure: dict) -> None:
    cls = getattr(errors, failure.get("error", ""), None)
    if not (isinstance(cls, type) and issubclass(cls, errors.OccflowError)):
        cls = errors.OccflowError
    raise cls(failure["reason"], failure.get("path"), failure.get("record"), failure.get("offset"))


def rasterize_dataset(config: RasterizeJobConfig) -> JobResult:
    """Rasterize every input file of `config` into the dataset directory `config.out` (idempotent, resumable).

    Returns:
        JobResult with the counts of this run and of the whole dataset.

    Raises:
        JobConfigError: missing inputs, an output directory written with other settings / inputs, or inputs that
            mix files with a future and test-split files without one.
        OccflowError (its subclass for the fault): in strict mode, the first bad record; complete shards and
            part files stay, and a rerun redoes only the unfinished tasks.
    """
    t0 = time.monotonic()
    inputs = expand_inputs(config.inputs)
    names = [task_name(p) for p in inputs]
    out_dir = Path(config.out).resolve()
    if out_dir.is_dir() and not (out_dir / RESOLVED_CONFIG).is_file() and any(e.name != LOCK for e in out_dir.iterdir()):
        raise JobConfigError(f"{out_dir} is not empty and holds no {RESOLVED_CONFIG}: not a rasterize output directory")
    out_dir.mkdir(parents=True, exist_ok=True)

    with open(out_dir / LOCK, "a") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise JobConfigError(f"another rasterize run is writing {out_dir}") from None
        _check_output_dir(out_dir, config, set(names))
        _clean_merge_temps(out_dir)
        return _run(config, out_dir, inputs, names, t0)


def _clean_merge_temps(out_dir: Path) -> None:
    """Remove temp files a killed run left beside the merged files (their finals are written by rename)."""
    finals = (MANIFEST, METADATA, REJECTS, RESOLVED_CONFIG)
    for entry in os.listdir(out_dir):
        if any(entry.startswith(f".{final}.tmp-") for final in finals):
            _remove(out_dir / entry)


def _run(config: RasterizeJobConfig, out_dir: Path, inputs: list[Path], names: list[str], t0: float) -> JobResult:
    ground_truth = inputs_have_future(inputs)  # before anything is written: a mix of kinds stops the job here
    fingerprints = {n: input_fingerprint(p) for p, n in zip(inputs, names)}
    todo = [(p, n) for p, n in zip(inputs, names) if not task_is_complete(out_dir, n, fingerprints[n])]
    if todo or not (out_dir / RESOLVED_CONFIG).is_file():  # a rerun with nothing to do rewrites nothing
        _write_resolved_config(out_dir, config, inputs)
    log.info("%d input files, %d already done, %d to rasterize into %s",
             len(inputs), len(inputs) - len(todo), len(todo), out_dir)
    dataset_meta = _dataset_meta(config, ground_truth)
    scenes, tasks_run = 0, len(todo)
    exclude = required_exclusions(out_dir, inputs, names)  # from what is known now; checked again below
    for attempt in range(3):
        if todo:  # the merged files describe a finished dataset; while tasks run there is none
            for final in (MANIFEST, METADATA, REJECTS):
                (out_dir / final).unlink(missing_ok=True)
            scenes += _run_tasks(config, out_dir, todo, exclude, dataset_meta, len(inputs))
        missing = [n for n in names if not task_is_complete(out_dir, n)]
        if missing:
            raise RuntimeError(f"tasks {missing} finished without their part files or shards in {out_dir}")
        exclude = required_exclusions(out_dir, inputs, names)
        todo = [(p, n) for p, n in zip(inputs, names) if exclude[n] != _recorded_exclusions(out_dir, n)]
        if not todo:
            break
        log.info("%d input files repeat scenario ids of earlier files; redoing them without those records", len(todo))
    else:
        raise RuntimeError(f"duplicate scenario ids across input files did not settle after 3 passes in {out_dir}")
    num_samples, num_rejects, num_shards = _merge(out_dir, names, dataset_meta)
    if num_samples == 0:
        raise EmptyDatasetError(
            f"no sample: the {len(inputs)} input file(s) gave {num_rejects} rejected record(s) and nothing to "
            f"rasterize (reasons in {out_dir / REJECTS}); no dataset was written", str(out_dir))
    return JobResult(out_dir, len(inputs), tasks_run, len(inputs) - tasks_run, scenes, num_samples, num_rejects,
                     num_shards, time.monotonic() - t0)


def _run_tasks(config: RasterizeJobConfig, out_dir: Path, todo: list[tuple[Path, str]], exclude: dict[str, tuple],
               dataset_meta: dict, num_inputs: int) -> int:
    """Run the tasks of `todo` on the configured executor; the number of scenes read (the first strict failure raises)."""
    failure = None
    executor = make_executor(config.executor, config.workers, config.address)
    try:
        queue = executor.progress_queue() if config.progress else None
        tasks = [
            RasterizeTask(
                name=n, input_path=str(p), out_dir=str(out_dir), format=config.format, grid=config.grid,
                raster=config.raster, samples_per_shard=config.samples_per_shard, strict=config.strict,
                dataset_meta=dataset_meta, reporter=None if queue is None else QueueReporter(queue, n),
                window_stride=config.window_stride,
                exclude=exclude.get(n, ()),
            )
            for p, n in todo
        ]
        with JobProgress(num_inputs, num_inputs - len(todo), queue, enabled=config.progress) as progress:
            results = executor.map(run_task, tasks)
            try:
                for res in results:
                    progress.task_done(res.task, res.num_scenes)
                    for rej in res.rejects:
                        log.warning("rejected %s record %s: %s", rej.get("path"), rej.get("record"), rej.get("reason"))
                    if res.failure is not None:
                        failure = res.failure
                        log.error("strict mode: stopping at %s record %s: %s",
                                  failure.get("path"), failure.get("record"), failure.get("reason"))
                        break
                    log.info("%s: %d samples in %d shards, %d rejected, %.1f s",
                             res.input_path, res.num_samples, len(res.shards), len(res.rejects), res.seconds)
            finally:
                results.close()  # cancels tasks not started yet; running ones finish and keep their parts
            scenes = progress.scenes
    finally:
        executor.close()
    if failure is not None:
        _reraise_failure(failure)
    return scenes
