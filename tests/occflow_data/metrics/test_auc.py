"""Keras-2.13 interpolated PR-AUC: hand-computed values, the bucketing at threshold edges, and a brute-force twin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from occflow_data.metrics import NUM_THRESHOLDS, pr_auc
from occflow_data.metrics.auc import pr_auc_buckets, pr_auc_from_buckets


def _grid(values: list[float]) -> np.ndarray:
    return np.asarray(values, np.float32).reshape(1, -1)


def test_perfect_separation_is_one():
    assert pr_auc(_grid([1, 0, 1, 0]), _grid([0.9, 0.1, 0.8, 0.0])) == pytest.approx(1.0, abs=1e-7)


def test_constant_prediction_is_the_positive_rate():
    # All cells in bucket 0: one interval with slope P / (P + N) and a zero P ratio guard.
    t = np.zeros((5, 7), np.float32)
    t[1, 2:5] = 1.0
    t[3, 0] = 1.0
    assert pr_auc(t, np.zeros_like(t)) == pytest.approx(4 / 35, rel=1e-6)


def test_two_level_interpolation_by_hand():
    # positives at p=1 (bucket 98) and p=0 (bucket 0), a negative at p=0:
    # interval 0: slope 1/2, intercept 1/2, P ratio 3 -> (1/2)(1 + ln(3)/2) / 2; interval 98: slope 1 -> 1/2.
    got = pr_auc(_grid([1, 1, 0]), _grid([1.0, 0.0, 0.0]))
    assert got == pytest.approx(0.5 + 0.25 * (1 + 0.5 * math.log(3)), abs=1e-6)


def test_no_positives_is_zero():
    assert pr_auc(np.zeros((4, 4), np.float32), np.linspace(0, 1, 16, dtype=np.float32).reshape(4, 4)) == 0.0


def test_labels_are_nonzero_truth_and_predictions_are_clipped():
    t, p = _grid([1, 0, 1, 0, 0]), _grid([0.7, 0.2, 0.4, 0.9, 0.05])
    assert pr_auc(t * np.float32(0.25), p) == pr_auc(t, p)
    assert pr_auc(t, p * np.float32(3) - np.float32(1)) == pr_auc(t, np.clip(p * np.float32(3) - np.float32(1), 0, 1))


def test_bucket_index_at_edges():
    # b = max(ceil(float32(p * 99)) - 1, 0): exact multiples of 1/99 fall in the lower bucket.
    edges = (np.arange(NUM_THRESHOLDS) / 99.0).astype(np.float32)
    for v in [0.0, edges[1], edges[50], np.nextafter(edges[50], np.float32(1)), edges[98], np.float32(1.0),
              np.float32(0.5), np.float32(1e-9)]:
        pos, neg = pr_auc_buckets(_grid([1.0]), _grid([float(v)]))
        expected = max(math.ceil(np.float32(v) * np.float32(99)) - 1, 0)
        assert pos.tolist() == [1 if i == expected else 0 for i in range(NUM_THRESHOLDS)], v
        assert neg.sum() == 0


def _brute_force(true: np.ndarray, pred: np.ndarray) -> float:
    """Keras' formula in float64 with explicit thresholds (its non-optimized path), away from bucket edges."""
    thresholds = np.array([-1e-7] + [(i + 1) / 99 for i in range(98)] + [1 + 1e-7])
    p = np.clip(pred.ravel().astype(np.float64), 0, 1)
    y = true.ravel() != 0
    above = p[None, :] > thresholds[:, None]
    tp = (above & y).sum(1).astype(float)
    fp = (above & ~y).sum(1).astype(float)
    fn = y.sum() - tp
    total = 0.0
    for i in range(NUM_THRESHOLDS - 1):
        dtp, pa, pb = tp[i] - tp[i + 1], tp[i] + fp[i], tp[i + 1] + fp[i + 1]
        dp = pa - pb
        slope = dtp / dp if dp > 0 else 0.0
        intercept = tp[i + 1] - slope * pb
        ratio = pa / pb if (pa > 0 and pb > 0) else 1.0
        den = tp[i + 1] + fn[i + 1]
        total += slope * (dtp + intercept * math.log(ratio)) / den if den > 0 else 0.0
    return total


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_a_brute_force_twin(seed):
    rng = np.random.default_rng(seed)
    true = (rng.random((3, 40, 50)) < 0.2).astype(np.float32)
    pred = np.clip(true * 0.3 + rng.random((3, 40, 50)) * 0.7, 0, 1).astype(np.float32)
    # keep away from bucket edges, where float32 and float64 thresholds could disagree
    q = pred * 99
    pred = np.where(np.abs(q - np.round(q)) < 1e-3, pred + np.float32(0.002), pred).astype(np.float32)
    got = pr_auc(true, pred)
    assert got.shape == (3,) and got.dtype == np.float32
    for i in range(3):
        assert got[i] == pytest.approx(_brute_force(true[i], pred[i]), abs=2e-6)


def test_from_buckets_is_vectorized_over_leading_axes():
    rng = np.random.default_rng(5)
    true = (rng.random((2, 3, 8, 8)) < 0.3).astype(np.float32)
    pred = rng.random((2, 3, 8, 8)).astype(np.float32)
    pos, neg = pr_auc_buckets(true, pred)
    assert pos.shape == neg.shape == (2, 3, NUM_THRESHOLDS)
    assert (pos.sum(-1) == (true != 0).sum((-2, -1))).all()
    assert (neg.sum(-1) == (true == 0).sum((-2, -1))).all()
    all_at_once = pr_auc_from_buckets(pos, neg)
    one_by_one = np.array([[pr_auc(true[i, j], pred[i, j]) for j in range(3)] for i in range(2)])
    np.testing.assert_array_equal(all_at_once, one_by_one)
    with pytest.raises(ValueError, match="one shape"):
        pr_auc(true, pred[..., :4])


def _reference_buckets(true: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keras' bucket formula, one np.bincount per curve."""
    b = np.ceil(np.clip(pred.astype(np.float32), 0, 1) * np.float32(99)) - 1
    b = np.maximum(b, 0).astype(np.int64).reshape(-1)
    label = (true != 0).reshape(-1)
    return (np.bincount(b[label], minlength=NUM_THRESHOLDS), np.bincount(b[~label], minlength=NUM_THRESHOLDS))


@pytest.mark.parametrize("exact_cells", [None, 1])
def test_histograms_with_long_runs_and_edges(monkeypatch, exact_cells):
    # large constant areas (a one-counter loop would stall on them), random areas, edges and out-of-range values;
    # exact_cells=1 takes the np.bincount path meant for planes of 2**24 cells or more
    import occflow_data.metrics.auc as auc

    if exact_cells is not None:
        monkeypatch.setattr(auc, "_EXACT_CELLS", exact_cells)
    rng = np.random.default_rng(7)
    pred = np.zeros((3, 64, 96), np.float32)
    pred[0, 10:40] = 1.0
    pred[1] = rng.random((64, 96), dtype=np.float32) * 1.4 - 0.2
    pred[2] = (np.arange(100, dtype=np.float64) / 99).astype(np.float32)[rng.integers(0, 100, (64, 96))]
    true = (rng.random(pred.shape) < 0.3).astype(np.float32)
    true[0, :20] = 1.0
    pos, neg = pr_auc_buckets(true, pred)
    for i in range(3):
        want_pos, want_neg = _reference_buckets(true[i], pred[i])
        assert pos[i].tolist() == want_pos.tolist() and neg[i].tolist() == want_neg.tolist()
    assert pos[..., -1].sum() == neg[..., -1].sum() == 0  # nothing is above the last threshold


def test_labels_come_from_the_values_as_given():
    # a float64 label too small for float32 is still a positive
    true = np.array([[1e-50, 0.0, 0.0]])
    pred = np.array([[0.9, 0.1, 0.2]], np.float32)
    pos, neg = pr_auc_buckets(true, pred)
    assert pos.sum() == 1 and neg.sum() == 2
