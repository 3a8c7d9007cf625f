"""Every SPEC §4 metric of a batch, computed one waypoint plane at a time (the engine behind `compute_*_metrics`).

For each scenario and waypoint, the seven [H, W] input planes are checked for finiteness through their sums (a
float64 sum of float32 values is finite exactly when every value is), then the observed and occluded curves
(histogram, IoU sums), the flow EPE sums and the flow-grounded curve are computed in reused scratch planes, which
stay in cache. Where the warped origin is +0 outside a few cells (sparse occupancy), the flow-grounded curve is
computed on those cells only. A scenario's numbers never depend on the rest of its batch. With `only_valid`,
waypoints that the skip rule leaves out are not computed (their values are 0): the observed / occluded ones would be
0 anyway, and the flow ones do not count in the per-scenario means.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from ..memory import thread_cached
from .auc import (HISTOGRAM_BINS, NUM_THRESHOLDS, buckets_from_histograms, label_offsets, plane_histogram,
                  pr_auc_from_buckets)
from .inputs import WaypointInputs
from .result import MetricResult
from .warp import warp_plane_support

# (which dict, key) of the planes in the order they are checked
INPUT_PLANES = (
    ("true", "observed_occupancy"),
    ("true", "occluded_occupancy"),
    ("true", "flow_origin_occupancy"),
    ("true", "flow"),
    ("pred", "observed_occupancy"),
    ("pred", "occluded_occupancy"),
    ("pred", "flow"),
)
_F0, _F1 = np.float32(0.0), np.float32(1.0)


class _Scratch:
    """Scratch planes of one grid size."""

    def __init__(self, h: int, w: int):
        f = lambda: np.empty((h, w), np.float32)  # noqa: E731
        self.work, self.tx, self.ty, self.px, self.py = f(), f(), f(), f(), f()
        self.pred_all, self.true_all, self.warped = f(), f(), f()
        self.labels, self.index = np.empty((h, w), np.uint8), np.empty((h, w), np.uint8)
        self.mask, self.mask2 = np.empty((h, w), bool), np.empty((h, w), bool)


def waypoint_scratch(h: int, w: int) -> _Scratch:
    """This thread's scratch planes for an [h, w] grid (made once)."""
    return thread_cached(("waypoint_scratch", h, w), lambda: _Scratch(h, w))


@dataclass(frozen=True)
class WaypointSums:
    """What the metrics of B scenarios x K waypoints are made of (each scenario's from its own planes only).

    Attributes:
      has_observed, has_occluded, has_flow: bool [B, K], the skip rule's masks.
      observed_hist, occluded_hist, warped_hist: float64 [B, K, HISTOGRAM_BINS] AUC histograms.
      observed_sums, occluded_sums, warped_sums: float64 [B, K, 3] (sum P*T, sum T, sum P) for the soft IoU.
      epe_sums: float64 [B, K, 2] (sum of the end-point errors, number of cells with true flow).
      cells: H * W.
    """

    has_observed: np.ndarray
    has_occluded: np.ndarray
    has_flow: np.ndarray
    observed_hist: np.ndarray
    occluded_hist: np.ndarray
    warped_hist: np.ndarray
    observed_sums: np.ndarray
    occluded_sums: np.ndarray
    warped_sums: np.ndarray
    epe_sums: np.ndarray
    cells: int


def _check_finite(total: tuple[float, ...], which: str, key: str) -> None:
    if not all(math.isfinite(v) for v in total):
        raise ValueError(f"{which}[{key!r}] holds non-finite values")


def _curve(true: np.ndarray, pred: np.ndarray, s: _Scratch, hist: np.ndarray, sums: np.ndarray,
           sum_true: float, sum_pred: float) -> None:
    """AUC histogram and IoU sums of one (true, pred) plane pair, into `hist` [HISTOGRAM_BINS] and `sums` [3]."""
    hist[:] = plane_histogram(label_offsets(true, s.labels, s.mask), pred, s.work, s.index)
    np.multiply(pred, true, out=s.work)
    sums[0], sums[1], sums[2] = cv2.sumElems(s.work)[0], sum_true, sum_pred


def _sparse_curve(true_all: np.ndarray, warped: np.ndarray, pred_observed: np.ndarray, pred_occluded: np.ndarray,
                  support: np.ndarray, hist: np.ndarray, sums: np.ndarray, sum_true: float) -> None:
    """`_curve` of (true_all, clip(P_obs + P_occ, 0, 1) * warped) when `warped` is +0 outside the flat indices
    `support`: the prediction is 0 there (bucket 0, nothing to add), so only `support` is computed."""
    pred = pred_observed.reshape(-1)[support] + pred_occluded.reshape(-1)[support]
    np.clip(pred, _F0, _F1, out=pred)
    pred *= warped.reshape(-1)[support]
    true = true_all.reshape(-1)[support]
    labels = true != 0
    c = np.multiply(pred, np.float32(NUM_THRESHOLDS - 1))
    np.clip(c, _F0, np.float32(NUM_THRESHOLDS - 1), out=c)
    np.ceil(c, out=c)
    index = c.astype(np.intp)
    index += labels * NUM_THRESHOLDS
    hist[:] = np.bincount(index, minlength=HISTOGRAM_BINS)
    positives_outside = np.count_nonzero(true_all) - np.count_nonzero(labels)
    hist[0] += true_all.size - len(support) - positives_outside
    hist[NUM_THRESHOLDS] += positives_outside
    sums[0] = np.add.reduce(pred * true, dtype=np.float64)
    sums[1], sums[2] = sum_true, np.add.reduce(pred, dtype=np.float64)


def plane_epe(true_flow: np.ndarray, s: _Scratch, out: np.ndarray) -> None:
    """Sum of the end-point errors and the number of cells with true flow != (0, 0), into `out` [2]; s.px, s.py hold
    the predicted flow. In the reference's order: (T - P) * mask, then sqrt(dx * dx + dy * dy), all float32."""
    cv2.split(true_flow, [s.tx, s.ty])
    np.not_equal(s.tx, _F0, out=s.mask)
    np.not_equal(s.ty, _F0, out=s.mask2)
    s.mask |= s.mask2
    s.tx -= s.px
    s.ty -= s.py
    np.multiply(s.tx, s.mask, out=s.tx)
    np.multiply(s.ty, s.mask, out=s.ty)
    s.tx *= s.tx
    s.ty *= s.ty
    s.tx += s.ty
    np.sqrt(s.tx, out=s.tx)
    out[0], out[1] = cv2.sumElems(s.tx)[0], np.count_nonzero(s.mask)


def waypoint_sums(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], only_valid: bool) -> WaypointSums:
    """Histograms and sums of every metric at every waypoint.

    Args:
      true, pred: C-contiguous float32 arrays as `waypoint_inputs` returns them ([B, K, H, W], flows [..., 2]).
      only_valid: skip the waypoints the skip rule leaves out.

    Raises:
      ValueError: a plane holds NaN or infinity (naming the array).
    """
    arrays = [(true if which == "true" else pred)[key] for which, key in INPUT_PLANES]
    b, k_max, h, w = arrays[0].shape
    s = waypoint_scratch(h, w)
    flags = np.zeros((3, b, k_max), bool)
    hists = np.zeros((3, b, k_max, HISTOGRAM_BINS))
    sums = np.zeros((3, b, k_max, 3))
    epe = np.zeros((b, k_max, 2))
    for i in range(b):
        prev_obs = prev_occ = True  # waypoint -1 counts as non-empty
        for k in range(k_max):
            planes = [a[i, k] for a in arrays]
            to, tc, tf, tflow, po, pc, pflow = planes
            totals = [cv2.sumElems(p) for p in planes]
            for (which, key), total in zip(INPUT_PLANES, totals):
                _check_finite(total[:2], which, key)
            has_obs, has_occ = bool(to.max() > 0), bool(tc.max() > 0)
            has_flow = (has_obs and prev_obs) or (has_occ and prev_occ)
            flags[:, i, k] = has_obs, has_occ, has_flow
            prev_obs, prev_occ = has_obs, has_occ
            if has_obs or not only_valid:
                _curve(to, po, s, hists[0, i, k], sums[0, i, k], totals[0][0], totals[4][0])
            if has_occ or not only_valid:
                _curve(tc, pc, s, hists[1, i, k], sums[1, i, k], totals[1][0], totals[5][0])
            if only_valid and not has_flow:
                continue
            cv2.split(pflow, [s.px, s.py])
            plane_epe(tflow, s, epe[i, k])
            support = warp_plane_support(tf, s.px, s.py, s.warped)
            np.add(to, tc, out=s.true_all)
            np.clip(s.true_all, _F0, _F1, out=s.true_all)
            sum_true_all = cv2.sumElems(s.true_all)[0]
            if support is not None:
                _sparse_curve(s.true_all, s.warped, po, pc, support, hists[2, i, k], sums[2, i, k], sum_true_all)
                continue
            np.add(po, pc, out=s.pred_all)
            np.clip(s.pred_all, _F0, _F1, out=s.pred_all)
            s.warped *= s.pred_all  # clip(P_obs + P_occ, 0, 1) * warped origin
            _curve(s.true_all, s.warped, s, hists[2, i, k], sums[2, i, k], sum_true_all, cv2.sumElems(s.warped)[0])
    return WaypointSums(
        has_observed=flags[0], has_occluded=flags[1], has_flow=flags[2],
        observed_hist=hists[0], occluded_hist=hists[1], warped_hist=hists[2],
        observed_sums=sums[0], occluded_sums=sums[1], warped_sums=sums[2], epe_sums=epe, cells=h * w)


def iou_from_sums(sums: np.ndarray, cells: int) -> np.ndarray:
    """Soft IoU float32 [...] from (sum P*T, sum T, sum P) [..., 3]: I = mean(P*T), I / (mean(P) + mean(T) - I)."""
    f32 = np.float32
    inter, t, p = (sums[..., j] / cells for j in range(3))
    inter, t, p = inter.astype(f32), t.astype(f32), p.astype(f32)
    den = (p + t) - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den == 0, f32(0.0), inter / den).astype(f32)


def epe_from_sums(sums: np.ndarray) -> np.ndarray:
    """Mean end-point error float32 [...] from (sum, count) [..., 2]; 0 where no cell has true flow."""
    total, count = sums[..., 0].astype(np.float32), sums[..., 1].astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(count == 0, np.float32(0.0), total / count).astype(np.float32)


def auc_from_histograms(hist: np.ndarray) -> np.ndarray:
    """PR-AUC float32 [...] from `plane_histogram` counts [..., HISTOGRAM_BINS]."""
    return pr_auc_from_buckets(*buckets_from_histograms(hist))


def metric_results(sums: WaypointSums) -> dict[str, MetricResult]:
    """The 7 SPEC §4 metrics per scenario and waypoint, with the skip rule as their valid masks."""
    return {
        "vehicles_observed_auc": MetricResult(auc_from_histograms(sums.observed_hist), sums.has_observed),
        "vehicles_observed_iou": MetricResult(iou_from_sums(sums.observed_sums, sums.cells), sums.has_observed),
        "vehicles_occluded_auc": MetricResult(auc_from_histograms(sums.occluded_hist), sums.has_occluded),
        "vehicles_occluded_iou": MetricResult(iou_from_sums(sums.occluded_sums, sums.cells), sums.has_occluded),
        "vehicles_flow_epe": MetricResult(epe_from_sums(sums.epe_sums), sums.has_flow),
        "vehicles_flow_warped_occupancy_auc": MetricResult(auc_from_histograms(sums.warped_hist), sums.has_flow),
        "vehicles_flow_warped_occupancy_iou": MetricResult(iou_from_sums(sums.warped_sums, sums.cells),
                                                           sums.has_flow),
    }


def builtin_metrics(x: WaypointInputs) -> dict[str, MetricResult]:
    """The 7 SPEC §4 metrics of a batch in one pass, one waypoint plane at a time (ValueError on non-finite input)."""
    c = functools.partial(np.ascontiguousarray, dtype=np.float32)  # no copy for `waypoint_inputs`' arrays
    true = {"observed_occupancy": c(x.true_observed), "occluded_occupancy": c(x.true_occluded),
            "flow_origin_occupancy": c(x.true_flow_origin), "flow": c(x.true_flow)}
    pred = {"observed_occupancy": c(x.pred_observed), "occluded_occupancy": c(x.pred_occluded),
            "flow": c(x.pred_flow)}
    return metric_results(waypoint_sums(true, pred, x.only_valid))
