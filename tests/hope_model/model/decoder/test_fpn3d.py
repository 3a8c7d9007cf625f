from __future__ import annotations

import pytest
import torch

from hope_model.model.decoder import FPN3d
from hope_model.model.decoder.fpn3d import time_unroll_factors


def test_time_unrolls_1_2_4_8_across_p2_to_p6():
    fpn = FPN3d(6, 8, num_levels=5, num_steps=8, groups=2, dilations=(1, 2))
    assert [s.blocks[0].unroll_time for s in fpn.stages] == [True, True, True, False, False]
    assert [s.blocks[0].time_factor for s in fpn.stages] == [2, 2, 2, 1, 1]
    ps = [torch.randn(2, 6, 64 // 2**i, 64 // 2**i) for i in range(5)]  # P2..P6
    assert fpn(ps).shape == (2, 8, 8, 64, 64)


def test_six_waypoints_unroll_1_3_6():
    """Argoverse 2's 6 waypoints: one level triples T, the next doubles it."""
    fpn = FPN3d(6, 8, num_levels=5, num_steps=6, groups=2, dilations=(1,))
    assert [s.blocks[0].time_factor for s in fpn.stages] == [3, 2, 1, 1, 1]
    ps = [torch.randn(1, 6, 32 // 2**i, 32 // 2**i) for i in range(5)]
    assert fpn(ps).shape == (1, 8, 6, 32, 32)


def test_unroll_factors_and_their_limit():
    assert time_unroll_factors(8) == [2, 2, 2]
    assert time_unroll_factors(6) == [3, 2]
    assert time_unroll_factors(1) == []
    assert time_unroll_factors(7) == [7]
    with pytest.raises(ValueError, match="needs 6 time unrolls"):
        FPN3d(6, 8, 5, 64, 2, (1,))
    with pytest.raises(ValueError, match="integer >= 1"):
        time_unroll_factors(0)
