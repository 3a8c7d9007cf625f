"""The rasterize task: one input file -> its shards and part files (what every local or Ray worker runs)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import errors
from ..raster.config import RasterConfig
from ..schema.ids import id_for_log
from ..urls import is_url
from .inputs import changed_while_read, input_fingerprint
from ..atomic import write_bytes_atomic
from .parts import PARTS_DIR, SHARDS_DIR, _task_record_path, clean_task_outputs, jsonl_bytes, shard_name
from .config import output_settings
from .lock import task_lock
from .progress import QueueReporter


@dataclass(frozen=True)
class RasterizeTask:
    """One input file's work; plain and picklable so any executor can ship it.

    Fields:
        name: task name (prefix of its shard names and part files).
        input_path: absolute path (or URL) of the WOMD record file.
        out_dir: the dataset directory, or a dataset prefix URL of an object store (s3://bucket/prefix).
        format, grid, raster, samples_per_shard, strict, window_stride: as in RasterizeJobConfig.
        dataset_meta: the dataset metadata handed to write_shard (its has_ground_truth: the kind of every sample).
        reporter: called with the running number of scenes read, or None.
        exclude: (record, path, record there) of the records whose scenario id an earlier input file holds
            (rejected as duplicates of that one, see the module docstring).
        members: for an Argoverse 2 task, its scenario directories (records 0, 1, ...; readers/av2_inputs.py);
            input_path is then the first of them.
        lock_token: for a dataset prefix in an object store (out_dir a URL), the token of its run's lock
            (jobs.remote): a task whose run no longer holds the lock writes nothing.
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
    members: tuple[str, ...] = ()
    lock_token: str | None = None

    def fingerprint(self) -> dict | None:
        """The fingerprint of the task's input file, or of its Argoverse 2 scenario directories."""
        if self.members:
            from occflow_data.readers.av2_inputs import scenarios_fingerprint

            return scenarios_fingerprint(self.members)
        return input_fingerprint(self.input_path)

    def changed(self, before: dict | None) -> bool:
        """Whether the input changed since `before` (its fingerprint when the task began; a group of Argoverse 2
        directories by any of its files' size or mtime)."""
        return changed_while_read(before, self.fingerprint())

    def output_settings(self) -> dict[str, Any]:
        """The settings its bytes depend on (jobs.config.output_settings), recorded in its task record."""
        return output_settings(self.format, self.grid, self.samples_per_shard, self.raster, self.window_stride)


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


def _scenes(scenarios: Iterator, stride: int) -> Iterator[tuple[Any, int | None]]:
    """(scene, window start or None) of every scenario: a WOMD scene longer than 91 steps as its windows when
    stride."""
    from occflow_data.scenario.steps import is_long, windows

    for scenario in scenarios:
        if stride and is_long(scenario):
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
        "rasterize test-split files into their own --out", *(src.location() if src else ()))


def run_task(task: RasterizeTask) -> TaskResult:
    """Rasterize one input file into its shards, then write its part files (atomically, the manifest part last).

    Into a local directory: holding the directory's lock shared (jobs.lock: refused if the run it belongs to has
    ended). Into a dataset prefix of an object store (out_dir a URL): each shard staged in a local temp directory
    and uploaded whole as it completes, the parts uploaded after the shards, the manifest part last (jobs.remote).
    """
    if is_url(task.out_dir):
        return _run_task_to_bucket(task)
    with task_lock(task.out_dir):
        return TaskRun(task, Path(task.out_dir)).run()


def _run_task_to_bucket(task: RasterizeTask) -> TaskResult:
    from . import remote

    remote.check_token(task.out_dir, task.lock_token)  # before removing anything: a run that ended writes nothing
    remote.clean_task_objects(task.out_dir, task.name)
    with remote.staging_dir() as stage:
        run = TaskRun(task, stage, on_shard=lambda shard: _upload_and_drop(task.out_dir, stage, shard))
        result = run.run()
        if result.failure is None:
            remote.check_token(task.out_dir, task.lock_token)
            parts = stage / PARTS_DIR
            first = [parts / f"{task.name}.json", parts / f"{task.name}.rejects.jsonl"]
            remote.upload_files(task.out_dir, stage, first)
            remote.upload_files(task.out_dir, stage, [parts / f"{task.name}.parquet"])  # last: "this task is done"
    return result


def _upload_and_drop(prefix: str, stage: Path, shard: Path) -> None:
    """Upload a shard the task completed, then free its local space (local disk holds one shard at a time)."""
    from . import remote
    from occflow_data.atomic import remove_path

    remote.upload_shard(prefix, stage, shard)
    remove_path(shard)


class TaskRun:
    """One run of a task into a local directory `out_dir` (the dataset's, or a task's staging directory): reads its
    input, rejects what must be rejected, writes its shards (`on_shard` called with each as it completes) and its
    part files, the manifest part last."""

    def __init__(self, task: RasterizeTask, out_dir: Path, on_shard: Callable[[Path], None] | None = None):
        from occflow_data.schema import get_grid

        self.task = task
        self.out_dir = Path(out_dir)
        self.on_shard = on_shard
        self.grid = get_grid(task.grid)
        self.excluded = {record: (path, first) for record, path, first in task.exclude}
        self.rejects: list[dict] = []
        self.candidates: list[tuple[int, str]] = []  # (record, id) of the first record of each id that validated
        self.first_record: dict[str, int] = {}
        self.first_path: dict[str, str] = {}  # of an Argoverse 2 task, where each kept id is
        self.num_samples = 0
        self.rows: list[dict] = []
        self.shards: list[str] = []

    def run(self) -> TaskResult:
        from occflow_data.memory import reuse_freed_memory

        reuse_freed_memory()  # per-sample temporaries reuse freed memory instead of fresh pages (PERF)
        task, t0 = self.task, time.monotonic()
        shards_dir, parts_dir = self.out_dir / SHARDS_DIR, self.out_dir / PARTS_DIR
        shards_dir.mkdir(parents=True, exist_ok=True)
        parts_dir.mkdir(parents=True, exist_ok=True)
        clean_task_outputs(self.out_dir, task.name)
        fingerprint = task.fingerprint()  # before reading: a change from now on redoes the task
        try:
            self._write_shards(shards_dir)
        except errors.OccflowError as err:
            if not task.strict:  # bad input was rejected in _samples, so this is a fault of the output side
                raise
            # strict mode: stop at the first bad record, keeping the complete shards
            failure = _reject_row(err, task.name, task.input_path)
            clean_task_outputs(self.out_dir, task.name, keep_complete_shards=True)
            return self._result(failure, t0)
        if task.changed(fingerprint):
            clean_task_outputs(self.out_dir, task.name)
            raise errors.RecordFormatError("the input file changed while it was read; run again to read it anew",
                                           task.input_path)
        self._write_parts(parts_dir, fingerprint)
        return self._result(None, t0)

    def _result(self, failure: dict | None, t0: float) -> TaskResult:
        scenes = self.num_samples + len(self.rejects) + (failure is not None)
        return TaskResult(self.task.name, self.task.input_path, scenes, self.num_samples, tuple(self.rejects),
                          tuple(self.shards), failure, time.monotonic() - t0)

    def _write_shards(self, shards_dir: Path) -> None:
        from occflow_data.storage.shard import write_shards

        task = self.task
        for name, shard_rows in write_shards(task.format, shards_dir, self._samples(), task.dataset_meta,
                                             task.samples_per_shard, lambda k: shard_name(task.name, k, task.format)):
            self.rows.extend(shard_rows)
            self.shards.append(name)
            if self.on_shard is not None:
                self.on_shard(shards_dir / name)

    def _write_parts(self, parts_dir: Path, fingerprint: dict | None) -> None:
        from occflow_data.dataset import write_manifest

        task = self.task
        record = {"input": task.input_path, "fingerprint": fingerprint, "candidates": sorted(self.candidates),
                  "excluded": sorted([r, p, f] for r, (p, f) in self.excluded.items()),
                  "settings": task.output_settings()}
        write_bytes_atomic(_task_record_path(self.out_dir, task.name),
                           (json.dumps(record, sort_keys=True) + "\n").encode())
        write_bytes_atomic(parts_dir / f"{task.name}.rejects.jsonl", jsonl_bytes(self.rejects))
        write_manifest(parts_dir, self.rows, filename=f"{task.name}.parquet")  # atomic; last, it marks the task done

    def _report(self) -> None:
        if self.task.reporter is not None:
            self.task.reporter(self.num_samples + len(self.rejects))

    def _reject(self, err: errors.OccflowError, scenario_id: str | None = None) -> None:
        self.rejects.append(_reject_row(err, self.task.name, self.task.input_path, scenario_id))
        self._report()

    def _duplicate(self, scenario) -> errors.DuplicateScenarioError | None:
        """None for the first record of its id; else the error naming the first (of this file or an earlier one).

        Called for the records that validated and rasterized: only those are candidates to keep.
        """
        sid, src = scenario.scenario_id, scenario.source
        if sid in self.first_record:
            where = self.first_path[sid] if self.task.members else f"record {self.first_record[sid]} of this file"
        else:
            self.first_record[sid] = src.record
            self.first_path[sid] = src.path
            self.candidates.append((src.record, sid))
            if src.record not in self.excluded:
                return None
            path, first = self.excluded[src.record]
            where = f"{path}, record {first} (an earlier input file)"
        return errors.DuplicateScenarioError(
            f"scenario {id_for_log(sid)} is given again: the first, kept, is {where}", *src.location())

    def _scenarios(self) -> Iterator:
        from occflow_data.readers.av2 import iter_av2_scenarios
        from occflow_data.readers.womd import iter_scenarios

        task = self.task
        on_error = None if task.strict else self._reject
        if task.members:
            return iter_av2_scenarios(task.members, on_error=on_error, validate=False)
        return iter_scenarios(task.input_path, on_error=on_error, validate=False)

    def _sample(self, scenario) -> Any:
        """The compact sample of a scene; OccflowError for a scene to reject."""
        from occflow_data.raster.compact import rasterize_compact
        from occflow_data.scenario.validate import validate_scenario

        validate_scenario(scenario)
        _check_kind(scenario, bool(self.task.dataset_meta.get("has_ground_truth", True)))
        # compact layers in reused buffers: write_shard encodes each before the next is drawn
        sample = rasterize_compact(scenario, self.grid, self.task.raster, reuse=True)
        dup = self._duplicate(scenario)
        if dup is not None:
            raise dup
        return sample

    def _extra(self, src, window_start: int | None) -> dict:
        """The manifest fields a sample gets from its source."""
        from occflow_data.schema.timeline import WOMD

        extra = {
            "source_file": src.path,  # the input file; an Argoverse 2 scene's parquet
            "source_record": int(src.record),
            "source_offset": int(src.offset),
        }
        if self.grid.timeline != WOMD:  # the manifest says the waypoints where they are not WOMD's 8
            extra["num_waypoints"] = self.grid.num_waypoints
        if window_start is not None:
            extra["window_start"] = window_start
        return extra

    def _samples(self) -> Iterator[tuple[Any, dict]]:
        task = self.task
        for scenario, window_start in _scenes(self._scenarios(), task.window_stride):
            src = scenario.source
            try:
                sample = self._sample(scenario)
            except errors.OccflowError as err:
                if err.path is None:  # name the file and record even if the raiser did not
                    err = type(err)(err.reason, *(src.location() if src else (task.input_path,)))
                if task.strict:
                    raise err
                self._reject(err, scenario.scenario_id)
                continue
            except Exception as e:  # a bug, not bad input: fail the job, saying where
                raise RuntimeError(
                    f"{task.input_path}, record {src.record}: rasterizing scenario "
                    f"{id_for_log(scenario.scenario_id)} failed: {e!r}"
                ) from e
            yield sample, self._extra(src, window_start)
            self.num_samples += 1
            self._report()
