"""The learning-rate schedule as a pure function of the step: linear warmup, cosine annealing, then the SWA rate."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LrSchedule:
    """Cosine annealing from `base_lr` to `min_lr` over steps [warmup_steps, max_steps); `swa_lr` after that.

    Fields:
        base_lr: peak rate (AdamW 2.5e-4 in the HOPE report).
        max_steps: steps of the main phase.
        warmup_steps: linear warmup from base_lr / warmup_steps to base_lr.
        min_lr: rate the cosine ends at.
        swa_lr: constant rate of the SWA phase (steps >= max_steps).
    """

    base_lr: float
    max_steps: int
    warmup_steps: int = 0
    min_lr: float = 0.0
    swa_lr: float = 2.5e-5


def lr_at(step: int, s: LrSchedule) -> float:
    """Learning rate for optimizer step `step` (0-based)."""
    if step >= s.max_steps:
        return s.swa_lr
    if step < s.warmup_steps:
        return s.base_lr * (step + 1) / s.warmup_steps
    span = max(1, s.max_steps - s.warmup_steps)
    progress = (step - s.warmup_steps) / span
    return s.min_lr + 0.5 * (s.base_lr - s.min_lr) * (1.0 + math.cos(math.pi * progress))
