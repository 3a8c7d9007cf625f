"""The rasterize task: one input file -> its shards and part files (what every local or Ray worker runs)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import errors
from ..raster.config import RasterConfig
from ..schema.ids import id_for_log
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
        out_dir: the dataset directory.
        format, grid, raster, samples_per_shard, strict, window_stride: as in RasterizeJobConfig.
        dataset_meta: the dataset metadata handed to write_shard (its has_ground_truth: the kind of every sample).
        reporter: called with the running number of scenes read, or None.
        exclude: (record, path, record there) of the records whose scenario id an earlier input file holds
            (rejected as duplicates of that one, see the module docstring).
        members: for an Argoverse 2 task, its scenario directories (records 0, 1, ...; readers/av2_inputs.py);
            input_path is then the first of them.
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
    """Rasterize one input file into its shards, then write its part files (atomically, the manifest part last),
    holding the directory's lock shared (jobs.lock: refused if the run it belongs to has ended)."""
    with task_lock(task.out_dir):
        return _run_task(task)


def _run_task(task: RasterizeTask) -> TaskResult:
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.memory import reuse_freed_memory
    from occflow_data.readers.av2 import iter_av2_scenarios
    from occflow_data.readers.womd import iter_scenarios
    from occflow_data.schema.timeline import WOMD
    from occflow_data.scenario.validate import validate_scenario
    from occflow_data.schema import get_grid
    from occflow_data.storage import write_manifest
    from occflow_data.storage.shard import write_shards

    reuse_freed_memory()  # per-sample temporaries reuse freed memory instead of fresh pages (PERF)
    t0 = time.monotonic()
    out_dir = Path(task.out_dir)
    shards_dir, parts_dir = out_dir / SHARDS_DIR, out_dir / PARTS_DIR
    shards_dir.mkdir(parents=True, exist_ok=True)
    parts_dir.mkdir(parents=True, exist_ok=True)
    clean_task_outputs(out_dir, task.name)
    grid = get_grid(task.grid)
    fingerprint = task.fingerprint()  # before reading: a change from now on redoes the task
    excluded = {record: (path, first) for record, path, first in task.exclude}

    rejects: list[dict] = []
    candidates: list[tuple[int, str]] = []  # (record, id) of the first record of each id that validated
    first_record: dict[str, int] = {}
    first_path: dict[str, str] = {}  # of an Argoverse 2 task, where each kept id is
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
            where = first_path[sid] if task.members else f"record {first_record[sid]} of this file"
        else:
            first_record[sid] = src.record
            first_path[sid] = src.path
            candidates.append((src.record, sid))
            if src.record not in excluded:
                return None
            path, first = excluded[src.record]
            where = f"{path}, record {first} (an earlier input file)"
        return errors.DuplicateScenarioError(
            f"scenario {id_for_log(sid)} is given again: the first, kept, is {where}", *src.location())

    def samples() -> Iterator[tuple[dict, dict]]:
        nonlocal num_samples
        on_error = None if task.strict else on_reader_error
        if task.members:
            scenarios = iter_av2_scenarios(task.members, on_error=on_error, validate=False)
        else:
            scenarios = iter_scenarios(task.input_path, on_error=on_error, validate=False)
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
                    err = type(err)(err.reason, *(src.location() if src else (task.input_path,)))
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
                "source_file": src.path,  # the input file; an Argoverse 2 scene's parquet
                "source_record": int(src.record),
                "source_offset": int(src.offset),
            }
            if grid.timeline != WOMD:  # the manifest says the waypoints where they are not WOMD's 8
                extra["num_waypoints"] = grid.num_waypoints
            if window_start is not None:
                extra["window_start"] = window_start
            yield sample, extra
            num_samples += 1
            report()

    rows: list[dict] = []
    shards: list[str] = []
    try:
        for name, shard_rows in write_shards(task.format, shards_dir, samples(), task.dataset_meta,
                                             task.samples_per_shard, lambda k: shard_name(task.name, k, task.format)):
            rows.extend(shard_rows)
            shards.append(name)
    except errors.OccflowError as err:
        if not task.strict:  # bad input was rejected above, so this is a fault of the output side: fail the job
            raise
        # strict mode: stop at the first bad record, keeping the complete shards
        failure = _reject_row(err, task.name, task.input_path)
        clean_task_outputs(out_dir, task.name, keep_complete_shards=True)
        return TaskResult(task.name, task.input_path, num_samples + len(rejects) + 1, num_samples,
                          tuple(rejects), tuple(shards), failure, time.monotonic() - t0)

    if task.changed(fingerprint):
        clean_task_outputs(out_dir, task.name)
        raise errors.RecordFormatError("the input file changed while it was read; run again to read it anew",
                                       task.input_path)
    record = {"input": task.input_path, "fingerprint": fingerprint, "candidates": sorted(candidates),
              "excluded": sorted([r, p, f] for r, (p, f) in excluded.items()), "settings": task.output_settings()}
    write_bytes_atomic(_task_record_path(out_dir, task.name), (json.dumps(record, sort_keys=True) + "\n").encode())
    write_bytes_atomic(parts_dir / f"{task.name}.rejects.jsonl", jsonl_bytes(rejects))
    write_manifest(parts_dir, rows, filename=f"{task.name}.parquet")  # atomic; last, it marks the task done
    return TaskResult(task.name, task.input_path, num_samples + len(rejects), num_samples, tuple(rejects),
                      tuple(shards), None, time.monotonic() - t0)
