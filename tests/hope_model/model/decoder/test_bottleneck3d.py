from __future__ import annotations

import torch

from hope_model.model.decoder import Bottleneck3d, BottleneckStack


def test_transposed_bottleneck_doubles_time_and_keeps_space():
    block = Bottleneck3d(8, groups=2, dilation=3, unroll_time=True)
    assert block.conv[0].groups == 2 and block.conv[0].dilation == (1, 3, 3)
    y = block(torch.randn(2, 8, 2, 9, 11))
    assert y.shape == (2, 8, 4, 9, 11)


def test_identity_when_the_residual_branch_is_zero():
    block = Bottleneck3d(8, groups=4, dilation=2).eval()
    torch.nn.init.zeros_(block.expand[1].weight)  # BN gamma 0: residual branch outputs 0
    x = torch.randn(1, 8, 3, 6, 6)
    assert torch.equal(block(x), torch.relu(x))
    up = Bottleneck3d(8, groups=4, unroll_time=True).eval()
    torch.nn.init.zeros_(up.expand[1].weight)
    assert torch.equal(up(x), torch.relu(x).repeat_interleave(2, dim=2))  # temporal up-sample on the skip


def test_stack_unrolls_only_once():
    stack = BottleneckStack(8, 2, (1, 2, 4), unroll_time=True)
    assert [b.unroll_time for b in stack.blocks] == [True, False, False]
    assert stack(torch.randn(1, 8, 1, 5, 5)).shape == (1, 8, 2, 5, 5)
