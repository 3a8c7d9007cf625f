"""The 2022 occupancy-flow challenge metrics, vehicles only, with official parity and without TensorFlow (SPEC §4).

Per waypoint k: observed / occluded PR-AUC and soft IoU, flow EPE, and PR-AUC / soft IoU of the flow-grounded
occupancy clip(P_obs + P_occ, 0, 1) * warp(true flow-origin occupancy, P_flow) against clip(T_obs + T_occ, 0, 1).
Skip rules as `occupancy_flow_metrics.py` of waymo-open-dataset-tf-2-11-0==1.6.1: observed metrics only where
max(T_obs[k]) > 0, occluded likewise, flow metrics only where (obs[k] and obs[k-1]) or (occ[k] and occ[k-1]) are
non-empty (k-1 = -1 counts as non-empty); a scenario's metric is the mean over its kept waypoints, 0 if none.

Batches: the official function pools a whole batch into one AUC / IoU / EPE per waypoint (and applies the skip rule to
the batch). SPEC §4 reports the mean of per-scenario metrics instead, so every function here scores each scenario on
its own (exactly the official function called with a batch of one) and `compute_occupancy_flow_metrics` averages them.
The 7 registered metrics are computed together, one waypoint plane at a time, by `waypoint_scores.waypoint_sums`.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from ..schema.grids import NUM_WAYPOINTS
from ..schema.sample import gt_key
from .registry import MetricResult, get_metric, metric_names, register_metric
from .warp import warp_flow_origin
from .waypoint_scores import epe_from_sums, iou_from_sums, metric_results, plane_epe, waypoint_scratch, waypoint_sums

TRUE_KEYS = ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")
PRED_KEYS = ("observed_occupancy", "occluded_occupancy", "flow")
METRIC_NAMES = (
    "vehicles_observed_auc",
    "vehicles_observed_iou",
    "vehicles_occluded_auc",
    "vehicles_occluded_iou",
    "vehicles_flow_epe",
    "vehicles_flow_warped_occupancy_auc",
    "vehicles_flow_warped_occupancy_iou",
)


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


@dataclass(frozen=True)
class WaypointInputs:
    """True and predicted grids of B scenarios, float32; occupancies [B, 8, H, W], flows [B, 8, H, W, 2] (dx, dy).

    `only_valid`: compute the built-in metrics only at the waypoints the skip rule keeps (0 elsewhere).
    """

    true_observed: np.ndarray
    true_occluded: np.ndarray
    true_flow_origin: np.ndarray
    true_flow: np.ndarray
    pred_observed: np.ndarray
    pred_occluded: np.ndarray
    pred_flow: np.ndarray
    only_valid: bool = False

    @functools.cached_property
    def has_observed(self) -> np.ndarray:
        """bool [B, 8]: max(T_obs[k]) > 0."""
        return self.true_observed.max(axis=(-2, -1)) > 0

    @functools.cached_property
    def has_occluded(self) -> np.ndarray:
        """bool [B, 8]: max(T_occ[k]) > 0."""
        return self.true_occluded.max(axis=(-2, -1)) > 0

    @functools.cached_property
    def has_flow(self) -> np.ndarray:
        """bool [B, 8]: (obs[k] and obs[k-1]) or (occ[k] and occ[k-1]), with waypoint -1 counted as non-empty."""
        ones = np.ones_like(self.has_observed[:, :1])
        obs_prev = np.concatenate([ones, self.has_observed[:, :-1]], axis=1)
        occ_prev = np.concatenate([ones, self.has_occluded[:, :-1]], axis=1)
        return (self.has_observed & obs_prev) | (self.has_occluded & occ_prev)

    @functools.cached_property
    def true_all(self) -> np.ndarray:
        """float32 [B, 8, H, W]: clip(T_obs + T_occ, 0, 1)."""
        return np.clip(self.true_observed + self.true_occluded, np.float32(0.0), np.float32(1.0))

    @functools.cached_property
    def flow_grounded_pred(self) -> np.ndarray:
        """float32 [B, 8, H, W]: clip(P_obs + P_occ, 0, 1) * (true flow-origin occupancy warped by P_flow)."""
        pred_all = np.clip(self.pred_observed + self.pred_occluded, np.float32(0.0), np.float32(1.0))
        return pred_all * warp_flow_origin(self.true_flow_origin, self.pred_flow)

    @functools.cached_property
    def builtin_results(self) -> dict[str, MetricResult]:
        """All 7 SPEC §4 metrics at once, one waypoint plane at a time (raises ValueError on non-finite inputs)."""
        c = functools.partial(np.ascontiguousarray, dtype=np.float32)  # no copy for `waypoint_inputs`' arrays
        true = {"observed_occupancy": c(self.true_observed), "occluded_occupancy": c(self.true_occluded),
                "flow_origin_occupancy": c(self.true_flow_origin), "flow": c(self.true_flow)}
        pred = {"observed_occupancy": c(self.pred_observed), "occluded_occupancy": c(self.pred_occluded),
                "flow": c(self.pred_flow)}
        return metric_results(waypoint_sums(true, pred, self.only_valid))


def _builtin(name: str) -> None:
    """Register SPEC metric `name`: its slot of the results computed all at once."""
    register_metric(name)(lambda x: x.builtin_results[name])


for _name in METRIC_NAMES:
    _builtin(_name)


def _as_grids(arrays: Mapping[str, np.ndarray], keys: tuple[str, ...], which: str) -> dict[str, np.ndarray]:
    """Check keys and shapes ([B, 8, H, W], flow [..., 2]); return C-contiguous float32 arrays (finiteness is checked
    plane by plane while scoring)."""
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ValueError(f"{which} lacks {missing}; it needs {list(keys)}")
    out = {k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in keys}
    ref = out["observed_occupancy"].shape
    if len(ref) != 4 or ref[1] != NUM_WAYPOINTS or 0 in ref[2:]:
        raise ValueError(f"{which}['observed_occupancy'] must have shape [B, {NUM_WAYPOINTS}, H, W] (H, W > 0), "
                         f"got {ref}")
    for k, a in out.items():
        want = ref + (2,) if k == "flow" else ref
        if a.shape != want:
            raise ValueError(f"{which}[{k!r}] must have shape {want}, got {a.shape}")
    return out


def ground_truth_arrays(arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The metrics' `true` dict (TRUE_KEYS) from a sample or batch: each key as it is, or the dataset's
    gt_vehicles_<key> (so a batch of `open_dataset` / torch_adapters samples goes in unchanged)."""
    out = {}
    for k in TRUE_KEYS:
        if k in arrays:
            out[k] = arrays[k]
        elif gt_key("vehicles", k) in arrays:
            out[k] = arrays[gt_key("vehicles", k)]
    return out


def waypoint_inputs(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray],
                    only_valid: bool = False) -> WaypointInputs:
    """Checked metric inputs from the `true` (TRUE_KEYS or gt_vehicles_*) and `pred` (PRED_KEYS) dicts of
    [B, 8, H, W(, 2)] arrays."""
    t = _as_grids(ground_truth_arrays(true), TRUE_KEYS, "true")
    p = _as_grids(pred, PRED_KEYS, "pred")
    if t["observed_occupancy"].shape != p["observed_occupancy"].shape:
        raise ValueError(
            f"true and pred grids differ: {t['observed_occupancy'].shape} vs {p['observed_occupancy'].shape}"
        )
    return WaypointInputs(
        true_observed=t["observed_occupancy"],
        true_occluded=t["occluded_occupancy"],
        true_flow_origin=t["flow_origin_occupancy"],
        true_flow=t["flow"],
        pred_observed=p["observed_occupancy"],
        pred_occluded=p["occluded_occupancy"],
        pred_flow=p["flow"],
        only_valid=only_valid,
    )


def compute_waypoint_metrics(
    true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], names: Iterable[str] | None = None,
    only_valid: bool = False,
) -> dict[str, MetricResult]:
    """Every metric (or `names`) per scenario and waypoint, with the skip rule as the valid mask.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy [B, 8, H, W], flow [B, 8, H, W, 2]
        (or the same as the dataset's gt_vehicles_* keys).
      pred: observed_occupancy, occluded_occupancy [B, 8, H, W] in [0, 1], flow [B, 8, H, W, 2] in pixels.
      names: registered metric names; default all of them.
      only_valid: leave out (value 0) the waypoints the skip rule drops, instead of computing them too.

    Returns:
      name -> MetricResult(value float32 [B, 8], valid bool [B, 8]).

    Raises:
      ValueError: on a missing key, a wrong shape, non-finite values or an unknown metric name.
    """
    fns = {n: get_metric(n) for n in (metric_names() if names is None else names)}
    x = waypoint_inputs(true, pred, only_valid=only_valid)
    x.builtin_results  # noqa: B018 -- checks every plane for finiteness, whichever metrics are asked for
    return {n: fn(x) for n, fn in fns.items()}


def compute_per_scenario_metrics(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]) -> list[dict[str, float]]:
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

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy float [B, 8, H, W] and flow
        [B, 8, H, W, 2] (dx, dy) of the ground truth; or a batch with the dataset's gt_vehicles_* keys of them.
      pred: observed_occupancy, occluded_occupancy float [B, 8, H, W] and flow [B, 8, H, W, 2] (dx, dy, pixels).

    Returns:
      METRIC_NAMES -> float.

    Raises:
      ValueError: on a missing key, a wrong shape or non-finite values.
    """
    return mean_metrics(compute_per_scenario_metrics(true, pred))
