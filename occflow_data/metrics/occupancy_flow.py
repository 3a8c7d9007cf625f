"""The 2022 occupancy-flow challenge metrics, vehicles only, with official parity and without TensorFlow (SPEC §4).

Per waypoint k: observed / occluded PR-AUC and soft IoU, flow EPE, and PR-AUC / soft IoU of the flow-grounded
occupancy clip(P_obs + P_occ, 0, 1) * warp(true flow-origin occupancy, P_flow) against clip(T_obs + T_occ, 0, 1).
Skip rules as `occupancy_flow_metrics.py` of waymo-open-dataset-tf-2-11-0==1.6.1: observed metrics only where
max(T_obs[k]) > 0, occluded likewise, flow metrics only where (obs[k] and obs[k-1]) or (occ[k] and occ[k-1]) are
non-empty (k-1 = -1 counts as non-empty); a scenario's metric is the mean over its kept waypoints, 0 if none.

Batches: the official function pools a whole batch into one AUC / IoU / EPE per waypoint (and applies the skip rule to
the batch). SPEC §4 reports the mean of per-scenario metrics instead, so every function here scores each scenario on
its own (exactly the official function called with a batch of one) and `compute_occupancy_flow_metrics` averages them.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..schema.grids import NUM_WAYPOINTS
from .auc import pr_auc
from .registry import MetricResult, get_metric, metric_names, register_metric
from .warp import warp_flow_origin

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
_CHUNK = 4  # scenarios scored together (bounds memory; every array op is vectorized over a chunk)


def soft_iou(true: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Soft IoU over the last two axes: I = mean(P*T), I / (mean(P) + mean(T) - I), 0 where that is 0; float32 [...]."""
    f32 = np.float32
    inter = (pred * true).mean(axis=(-2, -1), dtype=np.float64).astype(f32)
    t = true.mean(axis=(-2, -1), dtype=np.float64).astype(f32)
    p = pred.mean(axis=(-2, -1), dtype=np.float64).astype(f32)
    den = (p + t) - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den == 0, f32(0.0), inter / den).astype(f32)


def flow_epe(true_flow: np.ndarray, pred_flow: np.ndarray) -> np.ndarray:
    """Mean end-point error over cells with true flow != (0, 0), 0 where there are none; float32 [...].

    Args:
      true_flow, pred_flow: float32 [..., H, W, 2] (dx, dy).
    """
    tx, ty = true_flow[..., 0], true_flow[..., 1]
    mask = (tx != 0) | (ty != 0)
    # (T - P) * mask, then sqrt(dx*dx + dy*dy), in float32 as the reference (masked cells give 0).
    dx = tx - pred_flow[..., 0]
    dy = ty - pred_flow[..., 1]
    dx *= dx
    dy *= dy
    dx += dy
    epe = np.sqrt(dx, out=dx)
    epe *= mask
    total = epe.sum(axis=(-2, -1), dtype=np.float64).astype(np.float32)
    count = np.count_nonzero(mask, axis=(-2, -1)).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(count == 0, np.float32(0.0), total / count).astype(np.float32)


@dataclass(frozen=True)
class WaypointInputs:
    """True and predicted grids of B scenarios, float32; occupancies [B, 8, H, W], flows [B, 8, H, W, 2] (dx, dy)."""

    true_observed: np.ndarray
    true_occluded: np.ndarray
    true_flow_origin: np.ndarray
    true_flow: np.ndarray
    pred_observed: np.ndarray
    pred_occluded: np.ndarray
    pred_flow: np.ndarray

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


@register_metric("vehicles_observed_auc")
def _observed_auc(x: WaypointInputs) -> MetricResult:
    return MetricResult(pr_auc(x.true_observed, x.pred_observed), x.has_observed)


@register_metric("vehicles_observed_iou")
def _observed_iou(x: WaypointInputs) -> MetricResult:
    return MetricResult(soft_iou(x.true_observed, x.pred_observed), x.has_observed)


@register_metric("vehicles_occluded_auc")
def _occluded_auc(x: WaypointInputs) -> MetricResult:
    return MetricResult(pr_auc(x.true_occluded, x.pred_occluded), x.has_occluded)


@register_metric("vehicles_occluded_iou")
def _occluded_iou(x: WaypointInputs) -> MetricResult:
    return MetricResult(soft_iou(x.true_occluded, x.pred_occluded), x.has_occluded)


@register_metric("vehicles_flow_epe")
def _flow_epe(x: WaypointInputs) -> MetricResult:
    return MetricResult(flow_epe(x.true_flow, x.pred_flow), x.has_flow)


@register_metric("vehicles_flow_warped_occupancy_auc")
def _flow_warped_auc(x: WaypointInputs) -> MetricResult:
    return MetricResult(pr_auc(x.true_all, x.flow_grounded_pred), x.has_flow)


@register_metric("vehicles_flow_warped_occupancy_iou")
def _flow_warped_iou(x: WaypointInputs) -> MetricResult:
    return MetricResult(soft_iou(x.true_all, x.flow_grounded_pred), x.has_flow)


def _as_grids(arrays: Mapping[str, np.ndarray], keys: tuple[str, ...], which: str) -> dict[str, np.ndarray]:
    """Check keys, shapes ([B, 8, H, W], flow [..., 2]) and finiteness; return float32 arrays."""
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ValueError(f"{which} lacks {missing}; it needs {list(keys)}")
    out = {k: np.asarray(arrays[k], dtype=np.float32) for k in keys}
    ref = out["observed_occupancy"].shape
    if len(ref) != 4 or ref[1] != NUM_WAYPOINTS:
        raise ValueError(f"{which}['observed_occupancy'] must have shape [B, {NUM_WAYPOINTS}, H, W], got {ref}")
    for k, a in out.items():
        want = ref + (2,) if k == "flow" else ref
        if a.shape != want:
            raise ValueError(f"{which}[{k!r}] must have shape {want}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{which}[{k!r}] holds non-finite values")
    return out


def waypoint_inputs(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]) -> WaypointInputs:
    """Validated metric inputs from the `true` (TRUE_KEYS) and `pred` (PRED_KEYS) dicts of [B, 8, H, W(, 2)] arrays."""
    t = _as_grids(true, TRUE_KEYS, "true")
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
    )


def compute_waypoint_metrics(
    true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], names: Iterable[str] | None = None
) -> dict[str, MetricResult]:
    """Every metric (or `names`) per scenario and waypoint, with the skip rule as the valid mask.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy [B, 8, H, W], flow [B, 8, H, W, 2].
      pred: observed_occupancy, occluded_occupancy [B, 8, H, W] in [0, 1], flow [B, 8, H, W, 2] in pixels.
      names: registered metric names; default all of them.

    Returns:
      name -> MetricResult(value float32 [B, 8], valid bool [B, 8]).

    Raises:
      ValueError: on a missing key, a wrong shape, non-finite values or an unknown metric name.
    """
    fns = {n: get_metric(n) for n in (metric_names() if names is None else names)}
    x = waypoint_inputs(true, pred)
    return {n: fn(x) for n, fn in fns.items()}


def compute_per_scenario_metrics(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]) -> list[dict[str, float]]:
    """The SPEC §4 metrics of each scenario of the batch (each one as the official code scores a batch of one).

    Args, Raises: as `compute_occupancy_flow_metrics`.

    Returns:
      One dict per scenario, METRIC_NAMES -> float.
    """
    if "observed_occupancy" not in true or np.ndim(true["observed_occupancy"]) != 4:
        waypoint_inputs(true, pred)  # raises, naming what is wrong
    rows: list[dict[str, float]] = []
    for start in range(0, len(true["observed_occupancy"]), _CHUNK):
        part_t = {k: v[start : start + _CHUNK] for k, v in true.items() if k in TRUE_KEYS}
        part_p = {k: v[start : start + _CHUNK] for k, v in pred.items() if k in PRED_KEYS}
        res = compute_waypoint_metrics(part_t, part_p, METRIC_NAMES)
        per = {n: r.per_scenario() for n, r in res.items()}
        rows.extend({n: float(per[n][i]) for n in METRIC_NAMES} for i in range(len(per[METRIC_NAMES[0]])))
    return rows


def mean_metrics(per_scenario: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Mean over scenarios of each of METRIC_NAMES (0 for an empty list)."""
    rows = list(per_scenario)
    return {n: (float(np.mean([r[n] for r in rows])) if rows else 0.0) for n in METRIC_NAMES}


def compute_occupancy_flow_metrics(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray]) -> dict[str, float]:
    """SPEC §4 metrics: the mean over the batch of per-scenario metrics.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy float [B, 8, H, W] and flow
        [B, 8, H, W, 2] (dx, dy) of the ground truth.
      pred: observed_occupancy, occluded_occupancy float [B, 8, H, W] and flow [B, 8, H, W, 2] (dx, dy, pixels).

    Returns:
      METRIC_NAMES -> float.

    Raises:
      ValueError: on a missing key, a wrong shape or non-finite values.
    """
    return mean_metrics(compute_per_scenario_metrics(true, pred))
