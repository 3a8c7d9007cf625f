"""Score challenge submissions against rasterized ground truth (the core of `occflow-data evaluate`, SPEC §6).

This module matches ids and sums up; scenarios are scored one at a time (a scenario's numbers never depend on the
others) by metrics.score_jobs, in this process or in `workers` processes. With workers, ground truth of a dataset
directory is read by the workers themselves (by manifest index), predictions of submission files travel still
compressed, in-memory arrays through shared memory (one copy), and the results are put back in ground-truth order,
so every number is the same for any number of workers. Workers are started by forkserver (spawn where there is
none), so a script that asks for workers needs the usual `if __name__ == "__main__":` guard.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ShardError
from ..schema.ids import first_repeat, id_for_log
from ..schema.sample import gt_key
from .occupancy_flow import METRIC_NAMES, TRUE_KEYS, mean_metrics
from .score_jobs import Job, run_in_workers, run_job
from .submission import SubmissionPredictions

GT_COLUMNS = ("scenario_id",) + tuple(gt_key("vehicles", f) for f in TRUE_KEYS)
_GT_KEYS = tuple(gt_key("vehicles", f) for f in TRUE_KEYS)
_CHUNK_LIGHT = 8  # scenarios a task when each travels as a dataset index and compressed bytes
_CHUNK_HEAVY = 1  # ... when arrays travel (about 18 MB a scenario)


@dataclass(frozen=True)
class EvaluationResult:
    """Metrics of the scenarios both in the ground truth and the predictions.

    Attributes:
      metrics: METRIC_NAMES -> mean over the scored scenarios (0 if none).
      per_scenario: scenario_id -> METRIC_NAMES -> float, in ground-truth order.
      missing_predictions: ground-truth scenarios without a prediction (not scored).
      unmatched_predictions: predicted scenarios without ground truth (not scored).
    """

    metrics: dict[str, float]
    per_scenario: dict[str, dict[str, float]]
    missing_predictions: list[str] = field(default_factory=list)
    unmatched_predictions: list[str] = field(default_factory=list)

    @property
    def num_scored(self) -> int:
        return len(self.per_scenario)

    def to_json(self) -> dict:
        """One JSON-ready object: the SPEC §4 names (means), counts, the id lists and the `per_scenario` map."""
        return {
            **self.metrics,
            "num_scenarios": self.num_scored,
            "missing_predictions": self.missing_predictions,
            "unmatched_predictions": self.unmatched_predictions,
            "per_scenario": self.per_scenario,
        }

    def format_table(self) -> str:
        """A human-readable summary."""
        lines = [f"scored scenarios: {self.num_scored}"]
        if self.missing_predictions:
            lines.append(f"ground truth without prediction ({len(self.missing_predictions)}, not scored): "
                         + _preview(self.missing_predictions))
        if self.unmatched_predictions:
            lines.append(f"predictions without ground truth ({len(self.unmatched_predictions)}, not scored): "
                         + _preview(self.unmatched_predictions))
        width = max(map(len, METRIC_NAMES))
        lines.append(f"{'metric':<{width}}  mean")
        lines += [f"{n:<{width}}  {self.metrics[n]:.6f}" for n in METRIC_NAMES]
        return "\n".join(lines)


def _preview(ids: list[str], n: int = 5) -> str:
    return ", ".join(ids[:n]) + (f", ... (+{len(ids) - n})" if len(ids) > n else "")


def available_workers() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _check_unique(ids: list[str], where: Path) -> None:
    """ShardError naming the first scenario id that two manifest rows share (rasterize never writes such a dataset)."""
    repeat = first_repeat(ids)
    if repeat is not None:
        sid, i, j = repeat
        raise ShardError(f"scenario {id_for_log(sid)} is in manifest rows {i} and {j}: a dataset must hold each "
                         "scenario once (re-rasterize it)", where)


def evaluate_submissions(
    gt_iter: Iterable[Mapping],
    predictions: Mapping[str, Mapping[str, np.ndarray]],
    scenario_ids: Iterable[str] | None = None,
    workers: int = 1,
    progress: Callable[[int, int | None], None] | None = None,
) -> EvaluationResult:
    """Score every ground-truth scenario that has a prediction.

    Args:
      gt_iter: samples with `scenario_id` and the gt_vehicles_{observed,occluded,flow_origin}_occupancy [K, H, W] and
        gt_vehicles_flow [K, H, W, 2] keys (SPEC §5), e.g. `open_dataset(DIR, columns=GT_COLUMNS)` (which workers
        read by themselves).
      predictions: scenario_id -> observed_occupancy, occluded_occupancy [K, H, W], flow [K, H, W, 2]
        (e.g. `read_submission(...)`, whose scenarios travel to workers still compressed).
      scenario_ids: if given, only these ground-truth scenarios count (others are neither scored nor missing).
      workers: processes that score (1: this one); the numbers do not depend on it.
      progress: called as progress(scored so far, total or None) after each scenario (e.g. a progress bar).

    Returns:
      The EvaluationResult.

    Raises:
      ValueError: a ground-truth scenario appears twice, or arrays have the wrong shape.
      ShardError: `gt_iter` is a Dataset whose manifest lists a scenario twice, or whose sample does not hold the
        scenario its manifest row names (checked the same way for any number of workers).
      OccflowError: as reading the ground truth or decoding a prediction raises it.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    from ..dataset.reader import Dataset  # not at import time: `occflow_data.metrics` stays light

    allowed = None if scenario_ids is None else set(scenario_ids)
    parallel = workers > 1
    dataset = gt_iter if isinstance(gt_iter, Dataset) else None
    total = None
    if dataset is not None:  # driven by the manifest, each sample checked against its row: the same for any workers
        ids = [str(sid) for sid in dataset.manifest.column("scenario_id").to_pylist()]
        _check_unique(ids, dataset.root / "manifest.parquet")
        total = sum(1 for sid in ids if sid in predictions and (allowed is None or sid in allowed))
        if parallel:
            workers = min(workers, -(-total // _CHUNK_LIGHT))
            parallel = workers > 1  # a handful of scenarios is scored sooner than processes start
    encoded = isinstance(predictions, SubmissionPredictions)  # decoded where scored, into reused buffers
    seen: set[str] = set()
    missing: list[str] = []

    def jobs() -> Iterator[Job]:
        if dataset is not None:
            samples = enumerate(ids)
        else:
            samples = ((s, str(s["scenario_id"])) for s in gt_iter)
        for truth, sid in samples:
            if sid in seen:
                raise ValueError(f"scenario {sid} appears twice in the ground truth")
            seen.add(sid)
            if allowed is not None and sid not in allowed:
                continue
            if sid not in predictions:
                missing.append(sid)
                continue
            if not isinstance(truth, int):
                truth = {k: truth[k] for k in _GT_KEYS}
            yield Job(sid, truth, predictions.encoded(sid) if encoded else predictions[sid])

    if parallel:
        chunk = _CHUNK_LIGHT if dataset is not None and encoded else _CHUNK_HEAVY
        rows = run_in_workers(jobs(), workers, chunk, dataset)
    else:
        rows = ((job.scenario_id, run_job(job, dataset)) for job in jobs())
    per_scenario = {}
    for sid, row in rows:
        per_scenario[sid] = row
        if progress is not None:
            progress(len(per_scenario), total)
    unmatched = [sid for sid in predictions if sid not in seen]
    return EvaluationResult(
        metrics=mean_metrics(per_scenario.values()),
        per_scenario=per_scenario,
        missing_predictions=missing,
        unmatched_predictions=unmatched,
    )


def evaluate_dataset(
    shards_dir: Path, submission_paths: Iterable[Path] | Path, scenario_ids: Iterable[str] | None = None,
    workers: int = 1, progress: Callable[[int, int | None], None] | None = None,
    subset: Iterable[str] | None = None,
) -> EvaluationResult:
    """Read the ground truth of a rasterized dataset and the submission files (or a directory of them), and score
    them with `workers` processes; every prediction is decoded (and so checked) once, unmatched ones included.

    `scenario_ids` is the challenge's list (a predicted scenario outside it is an error); `subset` scores only
    these scenes of a larger submission (the others are checked, not scored); `progress` as in
    `evaluate_submissions`.

    Raises:
        NoGroundTruthError: the dataset has no ground truth (rasterized from test-split records).
    """
    from ..dataset import open_dataset
    from ..dataset.metadata import dataset_grid_preset, require_ground_truth
    from .submission import read_submission

    require_ground_truth(shards_dir, "occflow-data evaluate")
    num_waypoints = dataset_grid_preset(shards_dir).num_waypoints  # every prediction must have the truth's

    ids = None if scenario_ids is None else list(scenario_ids)
    paths = [submission_paths] if isinstance(submission_paths, (str, Path)) else list(submission_paths)
    predictions = read_submission(paths, scenario_ids=ids, check_payloads=False, num_waypoints=num_waypoints)
    dataset = open_dataset(shards_dir, columns=list(GT_COLUMNS))
    scored = ids if subset is None else [sid for sid in subset if ids is None or sid in set(ids)]
    result = evaluate_submissions(dataset, predictions, scenario_ids=scored, workers=workers, progress=progress)
    for sid in result.unmatched_predictions:
        predictions.encoded(sid).check()
    return result
