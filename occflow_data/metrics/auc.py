"""Interpolated precision-recall AUC, bit-for-bit the arithmetic of Keras 2.13's
`tf.keras.metrics.AUC(num_thresholds=100, curve='PR', summation_method='interpolation')` (SPEC §4).

Keras' evenly-spaced-threshold path: thresholds -1e-7, 1/99, ..., 98/99, 1+1e-7; predictions clipped to [0, 1];
bucket b = max(ceil(float32(p * 99)) - 1, 0); labels bool(T); TP/FP per threshold i = count of b >= i (a reverse
cumulative sum of a histogram); then the Davis-Goadrich interpolation of `AUC.interpolate_pr_auc` in float32,
with its divide_no_nan and its guards on the P ratio. Counts are exact integers (float32 holds them exactly below
2**24 cells per curve, as Keras' float32 accumulators do).
"""

from __future__ import annotations

import numpy as np

NUM_THRESHOLDS = 100


def pr_auc_buckets(true: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-bucket positive and negative counts of each curve.

    Args:
      true: [..., H, W] labels; a cell is positive where it is non-zero.
      pred: [..., H, W] scores; clipped to [0, 1] as Keras does.

    Returns:
      (pos, neg): int64 [..., NUM_THRESHOLDS] histograms over the bucket index b.
    """
    lead = pred.shape[:-2]
    n = int(np.prod(lead, dtype=np.int64))
    b = np.clip(np.asarray(pred, dtype=np.float32), np.float32(0.0), np.float32(1.0))
    b *= np.float32(NUM_THRESHOLDS - 1)
    np.ceil(b, out=b)
    b -= np.float32(1.0)
    np.maximum(b, np.float32(0.0), out=b)
    # One histogram over (curve, bucket, label): index = (curve * T + bucket) * 2 + label.
    idx = b.astype(np.intp).reshape(n, -1)
    idx += (np.arange(n, dtype=np.intp) * NUM_THRESHOLDS)[:, None]
    idx *= 2
    idx += (np.asarray(true) != 0).reshape(n, -1)
    hist = np.bincount(idx.ravel(), minlength=n * NUM_THRESHOLDS * 2).reshape(lead + (NUM_THRESHOLDS, 2))
    return hist[..., 1], hist[..., 0]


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
    if true.shape != pred.shape:
        raise ValueError(f"true and pred must have one shape, got {true.shape} and {pred.shape}")
    return pr_auc_from_buckets(*pr_auc_buckets(true, pred))
