"""The 2022 occupancy-flow challenge metrics, vehicles only, with official parity and without TensorFlow (SPEC §4).

Per waypoint k: observed / occluded PR-AUC and soft IoU, flow EPE, and PR-AUC / soft IoU of the flow-grounded
occupancy clip(P_obs + P_occ, 0, 1) * warp(true flow-origin occupancy, P_flow) against clip(T_obs + T_occ, 0, 1).
Skip rules as `occupancy_flow_metrics.py` of waymo-open-dataset-tf-2-11-0==1.6.1: observed metrics only where
max(T_obs[k]) > 0, occluded likewise, flow metrics only where (obs[k] and obs[k-1]) or (occ[k] and occ[k-1]) are
non-empty (k-1 = -1 counts as non-empty); a scenario's metric is the mean over its kept waypoints, 0 if none.

Batches: the official function pools a whole batch into one AUC / IoU / EPE per waypoint (and applies the skip rule to
the batch). SPEC §4 reports the mean of per-scenario metrics instead, so every function here scores each scenario on
its own (exactly the official function called with a batch of one) and `compute_occupancy_flow_metrics` averages them.
The 7 built-in metrics are computed together, one waypoint plane at a time, by `waypoint_scores.builtin_metrics`;
the layers import one way: result, inputs -> waypoint_scores -> registry -> this module.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import cv2
import numpy as np

from .inputs import PRED_KEYS, TRUE_KEYS, WaypointInputs, ground_truth_arrays, waypoint_inputs
from .registry import get_metric, metric_names
from .result import METRIC_NAMES, MetricResult
from .waypoint_scores import builtin_metrics, epe_from_sums, iou_from_sums, plane_epe, waypoint_scratch

__all__ = ["METRIC_NAMES", "PRED_KEYS", "TRUE_KEYS", "MetricResult", "WaypointInputs", "compute_occupancy_flow_metrics",
           "compute_per_scenario_metrics", "compute_waypoint_metrics", "flow_epe", "ground_truth_arrays",
           "mean_metrics", "soft_iou", "waypoint_inputs"]


def soft_iou(true: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Soft IoU over the last two axes: I = mean(P*T), I / (mean(P) + mean(T) - I), 0 where that is 0; float32 [...]."""
    true = np.ascontiguousarray(true, dtype=np.float32)
    pred = np.ascontiguousarray(pred, dtype=np.float32)
    *lead, h, w = pred.shape
    n = int(np.prod(lead, dtype=np.int64))
    t, p = true.reshape(n, h, w), pred.reshape(n, h, w)
    prod = np.empty((h, w), np.float32)
    sums = np.zeros((n, 3))
    for i in range(n if h * w else 0):
        np.multiply(p[i], t[i], out=prod)
        sums[i] = cv2.sumElems(prod)[0], cv2.sumElems(t[i])[0], cv2.sumElems(p[i])[0]
    return iou_from_sums(sums, h * w).reshape(lead)


def flow_epe(true_flow: np.ndarray, pred_flow: np.ndarray) -> np.ndarray:
    """Mean end-point error over cells with true flow != (0, 0), 0 where there are none; float32 [...].

    Args:
      true_flow, pred_flow: float32 [..., H, W, 2] (dx, dy).
    """
    tflow = np.ascontiguousarray(true_flow, dtype=np.float32)
    pflow = np.ascontiguousarray(pred_flow, dtype=np.float32)
    *lead, h, w, _ = tflow.shape
    n = int(np.prod(lead, dtype=np.int64))
    t, p = tflow.reshape(n, h, w, 2), pflow.reshape(n, h, w, 2)
    s = waypoint_scratch(h, w)
    sums = np.zeros((n, 2))
    for i in range(n if h * w else 0):
        cv2.split(p[i], [s.px, s.py])
        plane_epe(t[i], s, sums[i])
    return epe_from_sums(sums).reshape(lead)


def compute_waypoint_metrics(
    true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], names: Iterable[str] | None = None,
    only_valid: bool = False,
) -> dict[str, MetricResult]:
    """Every metric (or `names`) per scenario and waypoint, with the skip rule as the valid mask.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy [B, K, H, W], flow [B, K, H, W, 2]
        (or the same as the dataset's gt_vehicles_* keys).
      pred: observed_occupancy, occluded_occupancy [B, K, H, W] in [0, 1], flow [B, K, H, W, 2] in pixels.
      names: registered metric names; default all of them.
      only_valid: leave out (value 0) the waypoints the skip rule drops, instead of computing them too.

    Returns:
      name -> MetricResult(value float32 [B, K], valid bool [B, K]).

    Raises:
      ValueError: on a missing key, a wrong shape, non-finite values or an unknown metric name.
    """
    names = metric_names() if names is None else tuple(names)
    for n in names:
        get_metric(n)  # an unknown name fails before any work
    x = waypoint_inputs(true, pred, only_valid=only_valid)
    builtin = builtin_metrics(x)  # the seven in one pass; it also checks every plane for finiteness
    return {n: builtin[n] if n in builtin else get_metric(n)(x) for n in names}


def compute_per_scenario_metrics(
    true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]
) -> list[dict[str, float]]:
    """The SPEC §4 metrics of each scenario of the batch (each one as the official code scores a batch of one).

    Args, Raises: as `compute_occupancy_flow_metrics`.

    Returns:
      One dict per scenario, METRIC_NAMES -> float; a scenario's numbers do not depend on the rest of the batch.
    """
    res = compute_waypoint_metrics(true, pred, METRIC_NAMES, only_valid=True)
    per = {n: r.per_scenario() for n, r in res.items()}
    return [{n: float(per[n][i]) for n in METRIC_NAMES} for i in range(len(per[METRIC_NAMES[0]]))]


def mean_metrics(per_scenario: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Mean over scenarios of each of METRIC_NAMES (0 for an empty list)."""
    rows = list(per_scenario)
    return {n: (float(np.mean([r[n] for r in rows])) if rows else 0.0) for n in METRIC_NAMES}


def compute_occupancy_flow_metrics(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]) -> dict[str, float]:
    """SPEC §4 metrics: the mean over the batch of per-scenario metrics.

    K, the waypoint count, is the dataset's (8 for WOMD, 6 for Argoverse 2): taken from `true`, `pred` must match.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy float [B, K, H, W] and flow
        [B, K, H, W, 2] (dx, dy) of the ground truth; or a batch with the dataset's gt_vehicles_* keys of them.
      pred: observed_occupancy, occluded_occupancy float [B, K, H, W] and flow [B, K, H, W, 2] (dx, dy, pixels).

    Returns:
      METRIC_NAMES -> float.

    Raises:
      ValueError: on a missing key, a wrong shape or non-finite values.
    """
    return mean_metrics(compute_per_scenario_metrics(true, pred))
