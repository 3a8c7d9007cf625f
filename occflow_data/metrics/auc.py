"""Interpolated precision-recall AUC, bit-for-bit the arithmetic of Keras 2.13's
`tf.keras.metrics.AUC(num_thresholds=100, curve='PR', summation_method='interpolation')` (SPEC §4).

Keras' evenly-spaced-threshold path: thresholds -1e-7, 1/99, ..., 98/99, 1+1e-7; predictions clipped to [0, 1];
bucket b = max(ceil(float32(p * 99)) - 1, 0); labels bool(T); TP/FP per threshold i = count of b >= i (a reverse
cumulative sum of a histogram); then the Davis-Goadrich interpolation of `AUC.interpolate_pr_auc` in float32,
with its divide_no_nan and its guards on the P ratio. Counts are exact integers (float32 holds them exactly below
2**24 cells per curve, as Keras' float32 accumulators do).

Histograms are taken one [H, W] plane at a time: c = ceil(clip(p * 99, 0, 99)) (the same float32 value as
ceil(clip(p, 0, 1) * 99)) plus 100 for a positive label, as one uint8 index, counted by `cv2.calcHist`; bucket b is
then max(c - 1, 0). The histogram is 2-D over (index, column % 4): runs of equal values (large empty areas) would
otherwise stall a one-counter-per-bin loop on the same counter.
"""

from __future__ import annotations

import cv2
import numpy as np

NUM_THRESHOLDS = 100
HISTOGRAM_BINS = 2 * NUM_THRESHOLDS  # index c + 100 * label, c = ceil(99 * clip(p)) in [0, 99]
_EXACT_CELLS = 1 << 24  # calcHist counts in float32, exact below this many cells
_LANES = 4  # column % 4: 4 counters per bin
_lanes_cache: dict[tuple[int, int], np.ndarray] = {}


def _lanes(h: int, w: int) -> np.ndarray:
    """uint8 [h, w] plane of column % _LANES (read-only, shared)."""
    lanes = _lanes_cache.get((h, w))
    if lanes is None:
        lanes = np.ascontiguousarray(np.broadcast_to((np.arange(w) % _LANES).astype(np.uint8), (h, w)))
        lanes.flags.writeable = False
        _lanes_cache[(h, w)] = lanes
    return lanes


def label_offsets(true: np.ndarray, out: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """uint8 [H, W]: 100 where `true` != 0, else 0 (the label part of the histogram index), into `out`."""
    np.not_equal(true, 0, out=mask)
    np.multiply(mask.view(np.uint8), np.uint8(NUM_THRESHOLDS), out=out)
    return out


def plane_histogram(labels: np.ndarray, pred: np.ndarray, scratch: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Counts of the index c + 100 * label over one plane.

    Args:
      labels: uint8 [H, W] from `label_offsets`.
      pred: float32 [H, W] scores.
      scratch: float32 [H, W], overwritten.
      index: uint8 [H, W], overwritten.

    Returns:
      float64 [HISTOGRAM_BINS] exact counts.
    """
    np.multiply(pred, np.float32(NUM_THRESHOLDS - 1), out=scratch)
    np.clip(scratch, np.float32(0.0), np.float32(NUM_THRESHOLDS - 1), out=scratch)
    np.ceil(scratch, out=scratch)
    np.copyto(index, scratch, casting="unsafe")
    index += labels
    if index.size < _EXACT_CELLS:
        hist = cv2.calcHist([index, _lanes(*index.shape)], [0, 1], None, [HISTOGRAM_BINS, _LANES],
                            [0, HISTOGRAM_BINS, 0, _LANES])
        return hist.sum(axis=1, dtype=np.float64)
    return np.bincount(index.reshape(-1), minlength=HISTOGRAM_BINS).astype(np.float64)


def buckets_from_histograms(hist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pos, neg) int64 [..., NUM_THRESHOLDS] bucket counts from `plane_histogram` counts [..., HISTOGRAM_BINS]."""
    h = np.asarray(hist).astype(np.int64).reshape(hist.shape[:-1] + (2, NUM_THRESHOLDS))
    out = np.zeros(h.shape, np.int64)
    out[..., 0] = h[..., 0] + h[..., 1]  # c = 0 and c = 1 both fall in bucket 0
    out[..., 1:-1] = h[..., 2:]
    return out[..., 1, :], out[..., 0, :]


def pr_auc_buckets(true: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-bucket positive and negative counts of each curve.

    Args:
      true: [..., H, W] labels; a cell is positive where it is non-zero.
      pred: [..., H, W] scores; clipped to [0, 1] as Keras does.

    Returns:
      (pos, neg): int64 [..., NUM_THRESHOLDS] histograms over the bucket index b.
    """
    pred = np.ascontiguousarray(pred, dtype=np.float32)
    *lead, h, w = pred.shape
    n = int(np.prod(lead, dtype=np.int64))
    t, p = np.asarray(true).reshape(n, h, w), pred.reshape(n, h, w)  # labels from the values as given
    labels, index, mask = np.empty((h, w), np.uint8), np.empty((h, w), np.uint8), np.empty((h, w), bool)
    scratch = np.empty((h, w), np.float32)
    hist = np.zeros((n, HISTOGRAM_BINS))
    for i in range(n if h * w else 0):
        hist[i] = plane_histogram(label_offsets(t[i], labels, mask), p[i], scratch, index)
    pos, neg = buckets_from_histograms(hist)
    return pos.reshape(tuple(lead) + (NUM_THRESHOLDS,)), neg.reshape(tuple(lead) + (NUM_THRESHOLDS,))


def pr_auc_from_buckets(pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """Keras' interpolated PR-AUC from bucket histograms [..., NUM_THRESHOLDS]; returns float32 [...]."""
    f32 = np.float32
    tp = np.cumsum(pos[..., ::-1], axis=-1)[..., ::-1].astype(f32)
    fp = np.cumsum(neg[..., ::-1], axis=-1)[..., ::-1].astype(f32)
    fn = tp[..., :1] - tp  # total positives - TP(i)
    with np.errstate(divide="ignore", invalid="ignore"):
        dtp = tp[..., :-1] - tp[..., 1:]
        p = tp + fp
        dp = p[..., :-1] - p[..., 1:]
        dp_pos = np.maximum(dp, f32(0.0))
        prec_slope = np.where(dp_pos == 0, f32(0.0), dtp / dp_pos)
        intercept = tp[..., 1:] - prec_slope * p[..., 1:]
        p_next = np.maximum(p[..., 1:], f32(0.0))
        ratio = np.where(p_next == 0, f32(0.0), p[..., :-1] / p_next)
        safe_p_ratio = np.where((p[..., :-1] > 0) & (p[..., 1:] > 0), ratio, f32(1.0))
        num = prec_slope * (dtp + intercept * np.log(safe_p_ratio))
        den = np.maximum(tp[..., 1:] + fn[..., 1:], f32(0.0))
        increment = np.where(den == 0, f32(0.0), num / den)
    return increment.astype(f32).sum(axis=-1, dtype=f32)


def pr_auc(true: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Interpolated PR-AUC of each [H, W] curve of `pred` against labels `true` != 0.

    Args:
      true: [..., H, W] labels.
      pred: [..., H, W] scores (clipped to [0, 1]).

    Returns:
      float32 [...]: the AUC per leading index (0 where there are no positives).
    """
    if np.shape(true) != np.shape(pred):
        raise ValueError(f"true and pred must have one shape, got {np.shape(true)} and {np.shape(pred)}")
    return pr_auc_from_buckets(*pr_auc_buckets(true, pred))
