"""Official-parity occupancy-flow metrics and challenge submission files, in numpy (no TensorFlow, no torch)."""

from .auc import NUM_THRESHOLDS, pr_auc
from .evaluate import GT_COLUMNS, EvaluationResult, evaluate_dataset, evaluate_submissions
from .inputs import PRED_KEYS, TRUE_KEYS, WaypointInputs
from .occupancy_flow import (
    compute_occupancy_flow_metrics,
    compute_per_scenario_metrics,
    compute_waypoint_metrics,
    flow_epe,
    ground_truth_arrays,
    mean_metrics,
    soft_iou,
)
from .registry import get_metric, metric_names, register_metric
from .result import METRIC_NAMES, MetricResult
from .score_jobs import score_scenario
from .submission import (
    EncodedPrediction,
    ScenarioPredictionArrays,
    SubmissionError,
    SubmissionInfo,
    SubmissionPredictions,
    read_submission,
    write_submission_files,
)
from .warp import warp_flow_origin

__all__ = [
    "EncodedPrediction",
    "GT_COLUMNS",
    "METRIC_NAMES",
    "NUM_THRESHOLDS",
    "PRED_KEYS",
    "TRUE_KEYS",
    "EvaluationResult",
    "MetricResult",
    "ScenarioPredictionArrays",
    "SubmissionError",
    "SubmissionInfo",
    "SubmissionPredictions",
    "WaypointInputs",
    "compute_occupancy_flow_metrics",
    "compute_per_scenario_metrics",
    "compute_waypoint_metrics",
    "evaluate_dataset",
    "evaluate_submissions",
    "flow_epe",
    "get_metric",
    "ground_truth_arrays",
    "mean_metrics",
    "metric_names",
    "pr_auc",
    "read_submission",
    "register_metric",
    "score_scenario",
    "soft_iou",
    "warp_flow_origin",
    "write_submission_files",
]
