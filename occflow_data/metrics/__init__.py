"""Official-parity occupancy-flow metrics (SPEC §4) and challenge submission files, in numpy (no TensorFlow, no torch)."""

from .auc import NUM_THRESHOLDS, pr_auc
from .occupancy_flow import (
    METRIC_NAMES,
    PRED_KEYS,
    TRUE_KEYS,
    WaypointInputs,
    compute_occupancy_flow_metrics,
    compute_per_scenario_metrics,
    compute_waypoint_metrics,
    flow_epe,
    mean_metrics,
    soft_iou,
)
from .registry import MetricResult, get_metric, metric_names, register_metric
from .warp import warp_flow_origin

__all__ = [
    "METRIC_NAMES",
    "NUM_THRESHOLDS",
    "PRED_KEYS",
    "TRUE_KEYS",
    "MetricResult",
    "WaypointInputs",
    "compute_occupancy_flow_metrics",
    "compute_per_scenario_metrics",
    "compute_waypoint_metrics",
    "flow_epe",
    "get_metric",
    "mean_metrics",
    "metric_names",
    "pr_auc",
    "register_metric",
    "soft_iou",
    "warp_flow_origin",
]
