"""Greedy stochastic weight averaging (HOPE report): a snapshot joins the running average only if validation holds.

The average starts from the weights at the end of the main phase, scored on validation. Each later snapshot makes a
candidate, the running mean including it; the candidate replaces the average only when its validation score is not
lower than the best so far. Floating-point parameters and buffers (BatchNorm running statistics included) are
averaged; integer buffers (`num_batches_tracked`) are taken from the newest accepted snapshot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import nn


class GreedySwa:
    """Running greedy average of model weights.

    Attributes:
        average: the averaged state dict (CPU tensors).
        count: number of snapshots in the average.
        best: validation score of the average.
    """

    def __init__(self, state_dict: dict[str, torch.Tensor], score: float):
        self.average = {k: v.detach().to("cpu", copy=True) for k, v in state_dict.items()}
        self.count = 1
        self.best = float(score)

    def candidate(self, state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The average that would result from adding `state_dict` (the average itself is unchanged)."""
        n = self.count
        out = {}
        for k, avg in self.average.items():
            new = state_dict[k].detach().to("cpu")
            out[k] = (avg * n + new.to(avg.dtype)) / (n + 1) if avg.is_floating_point() else new.clone()
        return out

    def offer(self, candidate: dict[str, torch.Tensor], score: float) -> bool:
        """Accept `candidate` (from `candidate()`) if `score` >= best; returns whether it was accepted."""
        if float(score) < self.best:
            return False
        self.average, self.count, self.best = candidate, self.count + 1, float(score)
        return True

    def state_dict(self) -> dict:
        return {"average": self.average, "count": self.count, "best": self.best}

    @classmethod
    def from_state_dict(cls, state: dict) -> GreedySwa:
        swa = cls.__new__(cls)
        swa.average = dict(state["average"])
        swa.count = int(state["count"])
        swa.best = float(state["best"])
        return swa


@contextlib.contextmanager
def swapped_weights(model: nn.Module, state_dict: dict[str, torch.Tensor]) -> Iterator[nn.Module]:
    """Temporarily load `state_dict` into `model` (e.g. to validate a candidate average), then restore."""
    saved = {k: v.detach().clone() for k, v in model.state_dict().items()}
    model.load_state_dict(state_dict)
    try:
        yield model
    finally:
        model.load_state_dict(saved)
