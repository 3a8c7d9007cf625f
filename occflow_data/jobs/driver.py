"""The rasterize driver: every input file of a job into one shard dataset, resumably, then the merged files.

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

Argoverse 2 inputs are scenario directories, one scene each: they are grouped into tasks of up to 256 directories
(readers/av2_inputs.py), each task named after its first directory and reading its directories as records 0, 1,
... A dataset holds one dataset's scenes: WOMD files and AV2 directories cannot share one, and the grid preset must
be for the inputs' dataset (`paper` / `challenge` for WOMD, `av2-paper` / `av2` for Argoverse 2).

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
import json
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .. import errors
from ..atomic import remove_path, write_bytes_atomic
from ..schema.ids import id_for_log
from ..dataset.names import CHECKSUMS_NAME as CHECKSUMS
from ..urls import SecretInURLError, check_url, is_url, redact
from ..dataset.names import LOCK_NAME as LOCK
from ..dataset.names import MANIFEST_NAME as MANIFEST
from ..dataset.names import METADATA_NAME as METADATA
from ..dataset.names import PARTS_DIR
from ..dataset.names import REJECTS_NAME as REJECTS
from ..dataset.names import RESOLVED_CONFIG_NAME as RESOLVED_CONFIG
from .config import JobConfigError, RasterizeJobConfig, read_json_file
from .executors import make_executor
from .lock import DirectoryLock
from .inputs import expand_inputs, input_fingerprint, inputs_have_future, task_name
from .parts import (
    _recorded_exclusions,
    jsonl_bytes,
    read_jsonl,
    read_task_record,
    required_exclusions,
    task_is_complete,
)
from .progress import JobProgress, QueueReporter
from .task import RasterizeTask, run_task

if TYPE_CHECKING:
    from . import remote

log = logging.getLogger(__name__)


class EmptyDatasetError(errors.OccflowError):
    """Every record of the job's inputs was rejected (or there were none): there is no dataset to write."""


@dataclass(frozen=True)
class JobResult:
    """Summary of a rasterize_dataset run.

    Fields:
        out_dir: the dataset directory (a URL for a dataset in an object store).
        num_tasks: input files of the job; tasks_run / tasks_skipped: redone now / already complete.
        num_scenes: records read in this run.
        num_samples, num_rejects, num_shards: totals of the whole dataset.
        seconds: wall time of this run.
    """

    out_dir: Path | str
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


def _check_output_dir(out_dir: Path, config: RasterizeJobConfig, task_names: set[str]) -> None:
    """Refuse to extend a directory written with other output settings, by another tool, or from other inputs."""
    resolved = out_dir / RESOLVED_CONFIG
    new_s = config.output_settings()
    if resolved.is_file():
        try:
            doc = read_json_file(resolved, "the job record")
            if not isinstance(doc, dict) or not isinstance(doc.get("config"), dict):
                raise JobConfigError("it holds no job config object")
            old = RasterizeJobConfig.from_dict(doc["config"])
        except (KeyError, ValueError, TypeError) as e:
            raise JobConfigError(f"{resolved} is unreadable ({e}); use another --out or remove it") from None
        diff = _settings_diff(old.output_settings(), new_s)
        if diff:
            raise JobConfigError(
                f"{out_dir} was rasterized with other settings ({diff}); use another --out directory or remove this one"
            )
    elif any(e.name != LOCK for e in out_dir.iterdir()):
        raise JobConfigError(f"{out_dir} is not empty and holds no {RESOLVED_CONFIG}: not a rasterize output directory")
    for name in sorted(task_names):  # per task too: resolved_config.json may have been edited or replaced
        record = read_task_record(out_dir, name)
        settings = record.get("settings") if record else None
        if isinstance(settings, dict) and (diff := _settings_diff(settings, new_s)):
            raise JobConfigError(
                f"{out_dir / PARTS_DIR / (name + '.json')}: the task of {redact(str(record.get('input', name)))} "
                f"was rasterized with other settings ({diff}) than this run's; one dataset holds one kind of sample: "
                "use another --out directory or remove this one"
            )
    parts = out_dir / PARTS_DIR
    if parts.is_dir():
        stale = sorted(e[: -len(".parquet")] for e in os.listdir(parts)
                       if e.endswith(".parquet") and not e.startswith(".") and e[: -len(".parquet")] not in task_names)
        if stale:
            raise JobConfigError(
                f"{out_dir} holds outputs of input files not given in this run (tasks {stale[:5]}"
                f"{' ...' if len(stale) > 5 else ''}); pass all of its inputs again, or use another --out"
            )


def _settings_diff(there: dict, now: dict) -> str:
    """The settings that differ, "grid: 'paper' there, 'challenge' now; ..." ('' when none do)."""
    keys = sorted(set(there) | set(now))
    return "; ".join(f"{k}: {there.get(k)!r} there, {now.get(k)!r} now" for k in keys if there.get(k) != now.get(k))


def _write_resolved_config(out_dir: Path, config: RasterizeJobConfig, inputs: list[Path | str],
                           members: dict[Path, tuple[Path, ...]], out_name: str | None = None) -> None:
    """DIR/resolved_config.json: the config (paths made absolute; `out` the dataset's name, `out_name` when it is
    a URL staged in `out_dir`) and the input files with their task names (an Argoverse 2 task with its scenario
    directories)."""
    patterns = tuple(p if is_url(p) else os.path.abspath(os.path.expanduser(p)) for p in config.inputs)
    config = dataclasses.replace(config, inputs=patterns, out=out_name or str(out_dir))
    doc = {
        "config": config.to_dict(),
        "inputs": [{"path": str(p), "task": task_name(p),
                    **({"scenario_dirs": [str(m) for m in members[p]]} if p in members else {})} for p in inputs],
    }
    data = (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode()
    path = out_dir / RESOLVED_CONFIG
    if not path.is_file() or path.read_bytes() != data:
        write_bytes_atomic(path, data)


def _dataset_meta(config: RasterizeJobConfig, ground_truth: bool = True) -> dict:
    """The dataset metadata without counts (shards record it, so it must not depend on what else is in DIR)."""
    from occflow_data.schema import get_grid
    from occflow_data.dataset import dataset_metadata

    meta = dataset_metadata(config.format, get_grid(config.grid), config.raster, has_ground_truth=ground_truth)
    meta.pop("counts", None)
    return json.loads(json.dumps(meta))  # JSON types only, so it compares equal to what metadata.json reads back


def _merge(out_dir: Path, names: list[str], dataset_meta: dict) -> tuple[int, int, int]:
    """Merge the task parts into rejects.jsonl, manifest.parquet, checksums.json and metadata.json (last); rewrite
    only what changed."""
    import pyarrow.parquet as pq

    from occflow_data.dataset import read_dataset_metadata, read_manifest, write_dataset_checksums, write_manifest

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

    rejects_bytes = jsonl_bytes(rejects)
    if not rows:  # nothing to describe: no dataset (the caller fails the job)
        for final in (METADATA, MANIFEST):
            (out_dir / final).unlink(missing_ok=True)
        _write_if_changed(out_dir / REJECTS, rejects_bytes)
        return 0, len(rejects), 0
    try:
        old_meta = read_dataset_metadata(out_dir)
    except (errors.OccflowError, OSError, ValueError):
        old_meta = None
    meta_changed = old_meta is None or any(old_meta.get(k) != v for k, v in meta.items())
    try:
        same_manifest = read_manifest(out_dir).to_pylist() == rows
    except (errors.OccflowError, OSError, ValueError):
        same_manifest = False
    rej_path = out_dir / REJECTS
    same_rejects = rej_path.is_file() and rej_path.read_bytes() == rejects_bytes
    # metadata.json last, so a directory (or prefix) with metadata.json is a complete dataset: removed first when
    # anything else changes, its checksum in checksums.json taken from the bytes it will have
    meta_files = _metadata_files(meta) if meta_changed or not (same_manifest and same_rejects) else {}
    if meta_files:
        (out_dir / METADATA).unlink(missing_ok=True)
    _write_if_changed(rej_path, rejects_bytes)
    if not same_manifest:
        write_manifest(out_dir, rows)
    metadata_bytes = meta_files.pop(METADATA, None)
    for rel, data in meta_files.items():  # a zarr dataset's group nodes (zarr.json, shards/zarr.json)
        _write_if_changed(out_dir / rel, data)
    write_dataset_checksums(out_dir, {METADATA: metadata_bytes} if metadata_bytes is not None else None)
    if metadata_bytes is not None:
        _write_if_changed(out_dir / METADATA, metadata_bytes)
    return len(rows), len(rejects), num_shards


def _write_if_changed(path: Path, data: bytes) -> None:
    if not path.is_file() or path.read_bytes() != data:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, data)


def _metadata_files(meta: dict) -> dict[str, bytes]:
    """The files dataset.write_dataset_metadata writes for `meta` (metadata.json and, for zarr, the group nodes),
    by relative path: rendered in a private temp directory, so the merge can write metadata.json last."""
    import tempfile

    from occflow_data.dataset import write_dataset_metadata

    with tempfile.TemporaryDirectory(prefix="occflow-meta-") as d:
        write_dataset_metadata(Path(d), meta)
        return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(Path(d).rglob("*")) if p.is_file()}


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
    if is_url(config.out):
        return _rasterize_to_bucket(config, t0)
    inputs, members = group_inputs(expand_inputs(config.inputs))
    names = [task_name(p) for p in inputs]
    out_dir = Path(config.out).resolve()
    if (
        out_dir.is_dir()
        and not (out_dir / RESOLVED_CONFIG).is_file()
        and any(e.name != LOCK for e in out_dir.iterdir())
    ):
        raise JobConfigError(f"{out_dir} is not empty and holds no {RESOLVED_CONFIG}: not a rasterize output directory")
    out_dir.mkdir(parents=True, exist_ok=True)

    with DirectoryLock(out_dir) as lock:  # removed when the job ends, if no task process still holds it
        _check_output_dir(out_dir, config, set(names))
        _clean_merge_temps(out_dir)
        lock.share()  # the tasks hold it too while they write (jobs.lock)
        return _run(config, out_dir, inputs, names, t0, members)


def _rasterize_to_bucket(config: RasterizeJobConfig, t0: float) -> JobResult:
    """rasterize_dataset into a dataset prefix of an object store: the same plan, tasks and merge over a local
    mirror of the prefix's small objects, with the commit protocol of jobs.remote."""
    from . import remote

    try:
        check_url(config.out)  # a URL with a secret in it is refused, never written anywhere
    except SecretInURLError as e:
        raise JobConfigError(f"--out: {e}") from None
    prefix = config.out.rstrip("/")
    inputs, members = group_inputs(expand_inputs(config.inputs))
    if members:
        raise JobConfigError(f"--out {redact(prefix)}: Argoverse 2 scenario directories are local; rasterize them "
                             "into a local directory (WOMD files and objects can go to a bucket)")
    names = [task_name(p) for p in inputs]
    with remote.ObjectLock(prefix) as lock, remote.staging_dir() as stage:
        bucket = remote.BucketOutput(prefix, stage, lock)
        bucket.pull()
        if bucket.others and not (stage / RESOLVED_CONFIG).is_file():
            raise JobConfigError(f"{redact(prefix)} is not empty and holds no {RESOLVED_CONFIG}: not a rasterize "
                                 "output prefix")
        try:
            _check_output_dir(stage, config, set(names))
        except JobConfigError as e:  # name the prefix, not the private mirror
            raise JobConfigError(str(e).replace(str(stage), redact(prefix))) from None
        return _run(config, stage, inputs, names, t0, members, bucket)


_MERGE_FINALS = "|".join(map(re.escape, (MANIFEST, METADATA, REJECTS, RESOLVED_CONFIG, CHECKSUMS, "zarr.json")))
_MERGE_TEMP = re.compile(rf"\.(?:{_MERGE_FINALS})\.tmp-\d+-[0-9a-f]{{8}}")


def _clean_merge_temps(out_dir: Path) -> None:
    """Remove temp files a killed run left beside the merged files (their finals are written by rename): exactly
    the names occflow_data.atomic.temp_path gives them, never another file."""
    for entry in os.listdir(out_dir):
        if _MERGE_TEMP.fullmatch(entry):
            remove_path(out_dir / entry)


def _run(config: RasterizeJobConfig, out_dir: Path, inputs: list[Path | str], names: list[str], t0: float,
         members: dict[Path, tuple[Path, ...]], bucket: remote.BucketOutput | None = None) -> JobResult:
    """Plan, run the tasks, merge. With `bucket`, `out_dir` is its local mirror (jobs.remote): the tasks write to
    the bucket, and the bucket is made equal to the mirror after each step (metadata.json last)."""
    check_inputs_dataset(inputs, members, config.grid)  # before anything is written, as the next one
    ground_truth = inputs_have_future(inputs)  # a mix of kinds stops the job here
    fingerprints = {n: task_fingerprint(p, members.get(p)) for p, n in zip(inputs, names)}
    settings = config.output_settings()
    shown = bucket.url if bucket else out_dir
    shard_sizes = (lambda: bucket.shard_sizes) if bucket else (lambda: None)
    todo = [(p, n) for p, n in zip(inputs, names)
            if not task_is_complete(out_dir, n, fingerprints[n], settings, shard_sizes())]
    if todo or not (out_dir / RESOLVED_CONFIG).is_file():  # a rerun with nothing to do rewrites nothing
        _write_resolved_config(out_dir, config, inputs, members, bucket.url if bucket else None)
    log.info("%d input files, %d already done, %d to rasterize into %s",
             len(inputs), len(inputs) - len(todo), len(todo), redact(str(shown)))
    dataset_meta = _dataset_meta(config, ground_truth)
    scenes, tasks_run = 0, len(todo)
    exclude = required_exclusions(out_dir, inputs, names)  # from what is known now; checked again below
    for _attempt in range(3):
        if todo:  # the merged files describe a finished dataset; while tasks run there is none
            for final in (METADATA, MANIFEST, REJECTS):
                (out_dir / final).unlink(missing_ok=True)
            if bucket:
                bucket.push()  # metadata.json first out of the bucket
            task_out = bucket.url if bucket else str(out_dir)
            scenes += _run_tasks(config, task_out, todo, exclude, dataset_meta, len(inputs), members,
                                 bucket.lock.token if bucket and bucket.lock else None)
            if bucket:
                bucket.pull()  # the tasks' parts and shards, as the workers left them
        missing = [n for n in names if not task_is_complete(out_dir, n, shard_sizes=shard_sizes())]
        if missing:
            raise RuntimeError(f"tasks {missing} finished without their part files or shards in "
                               f"{redact(str(shown))}")
        exclude = required_exclusions(out_dir, inputs, names)
        todo = [(p, n) for p, n in zip(inputs, names) if exclude[n] != _recorded_exclusions(out_dir, n)]
        if not todo:
            break
        log.info("%d input files repeat scenario ids of earlier files; redoing them without those records", len(todo))
    else:
        raise RuntimeError(f"duplicate scenario ids across input files did not settle after 3 passes in {out_dir}")
    num_samples, num_rejects, num_shards = _merge(out_dir, names, dataset_meta)
    if bucket:
        bucket.push()
    if num_samples == 0:
        where = f"{bucket.url}/{REJECTS}" if bucket else out_dir / REJECTS
        raise EmptyDatasetError(
            f"no sample: the {len(inputs)} input file(s) gave {num_rejects} rejected record(s) and nothing to "
            f"rasterize (reasons in {redact(str(where))}); no dataset was written", redact(str(shown)))
    return JobResult(shown, len(inputs), tasks_run, len(inputs) - tasks_run, scenes, num_samples, num_rejects,
                     num_shards, time.monotonic() - t0)


def group_inputs(paths: list[Path | str]) -> tuple[list[Path | str], dict[Path, tuple[Path, ...]]]:
    """The job's inputs: the WOMD files and objects, and each group of Argoverse 2 scenario directories as its first
    directory (sorted together), with {first directory: the group's directories}."""
    from ..readers.av2_inputs import group_scenario_dirs

    is_dir = lambda p: isinstance(p, Path) and p.is_dir()  # noqa: E731 - URLs stay strings
    members = group_scenario_dirs([p for p in paths if is_dir(p)])
    return sorted([p for p in paths if not is_dir(p)] + list(members), key=str), members


def task_fingerprint(path: Path | str, members: tuple[Path, ...] | None) -> dict | None:
    """The fingerprint of a task's input: of its file, or of its group of Argoverse 2 scenario directories."""
    from ..readers.av2_inputs import scenarios_fingerprint

    return scenarios_fingerprint(members) if members else input_fingerprint(path)


def check_inputs_dataset(inputs: list[Path | str], members: dict[Path, tuple[Path, ...]], grid: str) -> None:
    """JobConfigError unless the inputs are of one dataset (WOMD files or Argoverse 2 scenario directories) and
    `grid` is a preset for that dataset's timeline."""
    from ..schema.grids import get_grid, grids_for_timeline
    from ..schema.timeline import AV2, WOMD

    av2 = [p for p in inputs if p in members]
    womd = [p for p in inputs if p not in members]
    if av2 and womd:
        raise JobConfigError(f"the inputs mix WOMD files ({womd[0]}, ...) and Argoverse 2 scenario directories "
                             f"({av2[0]}, ...): a dataset holds one dataset's scenes; rasterize them into separate "
                             "--out directories")
    timeline = AV2 if av2 else WOMD
    preset = get_grid(grid)
    if preset.timeline != timeline:
        what = "Argoverse 2 scenario directories" if av2 else "WOMD files"
        raise JobConfigError(
            f"the inputs are {what} ({timeline.num_waypoints} waypoints, current step {timeline.current_step}), but "
            f"--grid {grid} is for {preset.timeline.dataset}: use --grid "
            f"{' or '.join(grids_for_timeline(timeline))}")


def _run_tasks(config: RasterizeJobConfig, out_dir: str, todo: list[tuple[Path | str, str]],
               exclude: dict[str, tuple], dataset_meta: dict, num_inputs: int,
               members: dict[Path, tuple[Path, ...]], lock_token: str | None = None) -> int:
    """Run the tasks of `todo` on the configured executor; the number of scenes read (the first strict failure
    raises)."""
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
                members=tuple(str(m) for m in members.get(p, ())),
                lock_token=lock_token,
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
