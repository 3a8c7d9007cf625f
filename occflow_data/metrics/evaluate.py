"""Score challenge submissions against rasterized ground truth (the core of `occflow-data evaluate`, SPEC §6)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..schema.sample import gt_key
from .occupancy_flow import METRIC_NAMES, TRUE_KEYS, compute_per_scenario_metrics, mean_metrics

GT_COLUMNS = ("scenario_id",) + tuple(gt_key("vehicles", f) for f in TRUE_KEYS)
_CHUNK = 4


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


def _chunks(items: Iterable, size: int) -> Iterator[list]:
    chunk: list = []
    for it in items:
        chunk.append(it)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def evaluate_submissions(
    gt_iter: Iterable[Mapping],
    predictions: Mapping[str, Mapping[str, np.ndarray]],
    scenario_ids: Iterable[str] | None = None,
) -> EvaluationResult:
    """Score every ground-truth scenario that has a prediction.

    Args:
      gt_iter: samples with `scenario_id` and the gt_vehicles_{observed,occluded,flow_origin}_occupancy [8, H, W] and
        gt_vehicles_flow [8, H, W, 2] keys (SPEC §5), e.g. `open_dataset(DIR, columns=GT_COLUMNS)`.
      predictions: scenario_id -> observed_occupancy, occluded_occupancy [8, H, W], flow [8, H, W, 2]
        (e.g. `read_submission(...)`).
      scenario_ids: if given, only these ground-truth scenarios count (others are neither scored nor missing).

    Returns:
      The EvaluationResult.

    Raises:
      ValueError: a ground-truth scenario appears twice, or arrays have the wrong shape.
    """
    allowed = None if scenario_ids is None else set(scenario_ids)
    seen: set[str] = set()
    missing: list[str] = []
    per_scenario: dict[str, dict[str, float]] = {}

    def matched() -> Iterator[tuple[str, Mapping]]:
        for sample in gt_iter:
            sid = str(sample["scenario_id"])
            if sid in seen:
                raise ValueError(f"scenario {sid} appears twice in the ground truth")
            seen.add(sid)
            if allowed is not None and sid not in allowed:
                continue
            if sid not in predictions:
                missing.append(sid)
                continue
            yield sid, sample

    for chunk in _chunks(matched(), _CHUNK):
        true = {f: np.stack([np.asarray(s[gt_key("vehicles", f)]) for _, s in chunk]) for f in TRUE_KEYS}
        preds = [predictions[sid] for sid, _ in chunk]
        pred = {k: np.stack([np.asarray(p[k]) for p in preds]) for k in ("observed_occupancy", "occluded_occupancy",
                                                                        "flow")}
        for (sid, _), row in zip(chunk, compute_per_scenario_metrics(true, pred)):
            per_scenario[sid] = row
    unmatched = [sid for sid in predictions if sid not in seen]
    return EvaluationResult(
        metrics=mean_metrics(per_scenario.values()),
        per_scenario=per_scenario,
        missing_predictions=missing,
        unmatched_predictions=unmatched,
    )


def evaluate_dataset(
    shards_dir: Path, submission_paths: Iterable[Path], scenario_ids: Iterable[str] | None = None
) -> EvaluationResult:
    """Read the ground truth of a rasterized dataset and the submission files, and score them."""
    from .. import open_dataset
    from .submission import read_submission

    ids = None if scenario_ids is None else list(scenario_ids)
    predictions = read_submission(list(submission_paths), scenario_ids=ids)
    dataset = open_dataset(shards_dir, columns=list(GT_COLUMNS))
    return evaluate_submissions(iter(dataset), predictions, scenario_ids=ids)
