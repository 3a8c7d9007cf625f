from __future__ import annotations

import pytest
import torch

from hope_model.decoder import FPN3d


def test_time_unrolls_1_2_4_8_across_p2_to_p6():
    fpn = FPN3d(6, 8, num_levels=5, num_steps=8, groups=2, dilations=(1, 2))
    assert [s.blocks[0].unroll_time for s in fpn.stages] == [True, True, True, False, False]
    ps = [torch.randn(2, 6, 64 // 2**i, 64 // 2**i) for i in range(5)]  # P2..P6
    assert fpn(ps).shape == (2, 8, 8, 64, 64)
    with pytest.raises(ValueError, match="power of 2"):
        FPN3d(6, 8, 5, 6, 2, (1,))
