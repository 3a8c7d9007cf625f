"""Scoring scenario jobs for evaluate: one scenario's metrics, in this process or in worker processes.

A job is one scenario: its truth as arrays or as an index into the dataset each worker opens itself, its prediction
as arrays or still compressed. With workers, chunks of jobs are handed out at most two per worker; arrays travel
through a shared-memory ring (one copy), errors come back with their fields and are raised again unchanged, and
rows are put back in job order, so every number is the same for any number of workers.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import OccflowError, ShardError
from ..parallel import SharedArrayRing, SharedArrays, chunked, in_order, map_completed
from ..schema.ids import id_for_log
from ..schema.sample import gt_key
from ..memory import thread_cached
from .occupancy_flow import PRED_KEYS, TRUE_KEYS, compute_per_scenario_metrics
from .submission import EncodedPrediction, empty_prediction

if TYPE_CHECKING:
    from ..dataset.reader import Dataset


def score_scenario(truth: Mapping, prediction: Mapping) -> dict[str, float]:
    """SPEC §4 metrics of one scenario: `truth` holds the gt_vehicles_* arrays [K, H, W(, 2)] of SPEC §5,
    `prediction` observed_occupancy, occluded_occupancy [K, H, W] and flow [K, H, W, 2]."""
    true = {f: np.asarray(truth[gt_key("vehicles", f)])[None] for f in TRUE_KEYS}
    pred = {k: np.asarray(prediction[k])[None] for k in PRED_KEYS}
    return compute_per_scenario_metrics(true, pred)[0]


@dataclass(frozen=True)
class Job:
    """One scenario to score: truth as arrays (maybe in shared memory) or as an index into the worker's dataset
    (None: only check the prediction); the prediction as arrays (maybe in shared memory) or still compressed."""

    scenario_id: str
    truth: Mapping | SharedArrays | int | None
    prediction: Mapping | SharedArrays | EncodedPrediction


def _arrays_of(job: Job) -> dict[str, np.ndarray]:
    """The in-memory arrays of a job, as "truth/<key>" and "prediction/<key>"."""
    return {f"{part}/{k}": v for part in ("truth", "prediction") if isinstance(getattr(job, part), Mapping)
            for k, v in getattr(job, part).items()}


def _ship(job: Job, arrays: dict[str, np.ndarray], ring: SharedArrayRing) -> Job:
    """`job` with its `arrays` moved into a block of `ring` (unchanged, to be pickled, when they do not fit)."""
    ref = ring.put(arrays)
    if ref is None:
        return job
    parts = {p: ref if isinstance(getattr(job, p), Mapping) else getattr(job, p) for p in ("truth", "prediction")}
    return Job(job.scenario_id, **parts)


def _unship(value, part: str):
    if not isinstance(value, SharedArrays):
        return value
    prefix = f"{part}/"
    return {k[len(prefix):]: v for k, v in value.open().items() if k.startswith(prefix)}


@dataclass(frozen=True)
class _Failure:
    """An error raised in a worker, carried back with its fields so that it is raised again unchanged."""

    kind: type
    reason: str
    path: str | None = None
    record: int | None = None
    offset: int | None = None

    def exception(self) -> Exception:
        if issubclass(self.kind, OccflowError):
            return self.kind(self.reason, path=self.path, record=self.record, offset=self.offset)
        return self.kind(self.reason)


_worker_dataset: Dataset | None = None


def _init_worker(dataset_root: str | None, columns: list[str] | None) -> None:
    global _worker_dataset
    import cv2

    cv2.setNumThreads(1)  # the processes are the parallelism
    if dataset_root is not None:  # opened here: a small start message does not wait on the worker's imports
        from ..dataset.reader import open_dataset

        _worker_dataset = open_dataset(Path(dataset_root), columns=columns)


def _decode_reusing(prediction: EncodedPrediction) -> dict[str, np.ndarray]:
    """Decode into this thread's buffers (fresh pages for every scenario cost more than the decoding)."""
    k = prediction.num_waypoints
    return prediction.decode(out=thread_cached(("evaluate.prediction", k), lambda: empty_prediction(k)))


def _truth_at(dataset: Dataset, i: int, scenario_id: str) -> Mapping:
    """Sample i of the dataset, which must hold the scenario its manifest row names (ShardError otherwise)."""
    truth = dataset[i]
    got = str(truth["scenario_id"])
    if got != scenario_id:
        row = dataset.manifest.slice(i, 1).to_pylist()[0]
        raise ShardError(
            f"manifest row {i} names scenario {id_for_log(scenario_id)}, but its sample ({row['shard']} sample "
            f"{row['index_in_shard']}) holds scenario {id_for_log(got)}: the manifest and the shards disagree "
            "(re-rasterize the dataset, or run occflow-data validate on it)", dataset.root / "manifest.parquet")
    return truth


def run_job(job: Job, dataset: Dataset | None) -> dict[str, float] | None:
    pred = _unship(job.prediction, "prediction")
    pred = _decode_reusing(pred) if isinstance(pred, EncodedPrediction) else pred
    if job.truth is None:
        return None
    truth = _truth_at(dataset, job.truth, job.scenario_id) if isinstance(job.truth, int) else \
        _unship(job.truth, "truth")
    return score_scenario(truth, pred)


def _run_chunk(jobs: list[Job]) -> list[dict[str, float] | None] | _Failure:
    """Worker side: the rows of a chunk, or the first error."""
    try:
        return [run_job(job, _worker_dataset) for job in jobs]
    except OccflowError as e:
        return _Failure(type(e), e.reason, e.path, e.record, e.offset)
    except (ValueError, KeyError, IndexError) as e:
        return _Failure(type(e), str(e))


class _Shipping:
    """Moves the in-memory arrays of chunks into shared blocks (a ring made at the first arrays, sized by them, with
    `blocks` blocks: one per scenario that can be in flight) and frees a chunk's blocks when its rows are back."""

    def __init__(self, blocks: int):
        self.blocks = blocks
        self.ring: SharedArrayRing | None = None

    def ship(self, part: list[Job]) -> list[Job]:
        out = []
        for job in part:
            arrays = _arrays_of(job)
            if arrays and self.ring is None:
                self.ring = SharedArrayRing(self.blocks, SharedArrayRing.size_of(arrays))
            out.append(_ship(job, arrays, self.ring) if arrays else job)
        return out

    def release(self, part: list[Job]) -> None:
        refs = {ref.block: ref for job in part for ref in (job.truth, job.prediction) if isinstance(ref, SharedArrays)}
        for ref in refs.values():
            self.ring.release(ref)

    def close(self) -> None:
        if self.ring is not None:
            self.ring.close()


def _rows_back(done: Iterator[tuple[int, list[Job], list | _Failure]],
               shipping: _Shipping) -> Iterator[tuple[int, tuple[list[Job], list]]]:
    """(index, (chunk, rows or the worker's error)) of each chunk as it comes back, its blocks freed."""
    for i, part, rows in done:
        shipping.release(part)
        yield i, (part, rows)


def run_in_workers(jobs: Iterable[Job], workers: int, chunk: int,
                  dataset: Dataset | None) -> Iterator[tuple[str, dict | None]]:
    """(scenario_id, row) of every job, in job order, computed by `workers` processes (at most 2 tasks each queued;
    a chunk's arrays are written to shared memory only when it is sent)."""
    in_flight = 2 * workers
    shipping = _Shipping(in_flight * chunk)
    initargs = (None, None) if dataset is None else (str(dataset.root), dataset.columns)
    done = map_completed(_run_chunk, map(shipping.ship, chunked(jobs, chunk)), workers, in_flight=in_flight,
                         initializer=_init_worker, initargs=initargs)
    try:
        for part, rows in in_order(_rows_back(done, shipping)):
            if isinstance(rows, _Failure):  # raised in job order: the error one worker would have met first
                raise rows.exception()
            yield from ((job.scenario_id, row) for job, row in zip(part, rows))
    finally:
        done.close()  # the pool is down before its blocks are unlinked
        shipping.close()
