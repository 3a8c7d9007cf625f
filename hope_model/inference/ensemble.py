"""Ensembles: the weighted average of several models' occupancy probabilities and flows (HOPE report)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

PREDICTION_KEYS = ("observed_occupancy", "occluded_occupancy", "flow")


def normalized_weights(weights: Sequence[float] | None, n: int) -> list[float]:
    """`weights` scaled to sum to 1 (equal weights if None).

    Raises:
        ValueError: wrong count, a negative weight, or all zero.
    """
    if weights is None:
        return [1.0 / n] * n
    weights = [float(w) for w in weights]
    if len(weights) != n:
        raise ValueError(f"{len(weights)} ensemble weights for {n} checkpoints; give one weight per checkpoint")
    if any(w < 0 for w in weights) or sum(weights) <= 0:
        raise ValueError(f"ensemble weights must be >= 0 and not all 0, got {weights}")
    total = sum(weights)
    return [w / total for w in weights]


def parse_weights(text: str | None) -> list[float] | None:
    """'0.6,0.4' -> [0.6, 0.4]; None -> None."""
    if text is None:
        return None
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"--weights must be comma-separated numbers like 0.6,0.4, got {text!r}") from None


def ensemble(predictions: Sequence[dict], weights: Sequence[float] | None = None) -> dict[str, torch.Tensor]:
    """Weighted average of predictions (dicts with PREDICTION_KEYS: probabilities and flows of the same shapes)."""
    w = normalized_weights(weights, len(predictions))
    out = {}
    for key in PREDICTION_KEYS:
        acc = w[0] * predictions[0][key]
        for wi, p in zip(w[1:], predictions[1:]):
            acc = acc + wi * p[key]
        out[key] = acc
    return out
