"""Greedy SWA: the running mean takes a snapshot only when the validation score does not drop."""

from __future__ import annotations

import torch
from torch import nn

from hope_model.swa import GreedySwa, swapped_weights


def _state(w: float, n: int) -> dict:
    return {"w": torch.full((2,), w), "bn.running_mean": torch.full((1,), w), "bn.num_batches_tracked": torch.tensor(n)}


def test_greedy_average_accepts_only_non_decreasing_scores():
    swa = GreedySwa(_state(1.0, 10), score=0.5)
    c = swa.candidate(_state(3.0, 20))
    assert c["w"].tolist() == [2.0, 2.0] and c["bn.num_batches_tracked"].item() == 20
    assert swa.average["w"].tolist() == [1.0, 1.0]  # candidate() leaves the average alone
    assert swa.offer(c, 0.5)  # equal: accepted
    assert swa.count == 2
    c = swa.candidate(_state(8.0, 30))  # (2*2 + 8) / 3 = 4
    assert c["w"].tolist() == [4.0, 4.0]
    assert not swa.offer(c, 0.49)  # validation dropped: rejected
    assert swa.count == 2 and swa.average["w"].tolist() == [2.0, 2.0] and swa.best == 0.5
    c = swa.candidate(_state(5.0, 40))  # (2*2 + 5) / 3 = 3
    assert swa.offer(c, 0.7)
    assert swa.average["w"].tolist() == [3.0, 3.0] and swa.average["bn.running_mean"].item() == 3.0
    again = GreedySwa.from_state_dict(swa.state_dict())
    assert again.count == 3 and again.best == 0.7 and torch.equal(again.average["w"], swa.average["w"])


def test_swapped_weights_restores_the_model():
    m = nn.Linear(2, 1)
    before = {k: v.clone() for k, v in m.state_dict().items()}
    other = {k: torch.zeros_like(v) for k, v in before.items()}
    with swapped_weights(m, other):
        assert torch.count_nonzero(m.weight) == 0
    assert all(torch.equal(m.state_dict()[k], v) for k, v in before.items())
