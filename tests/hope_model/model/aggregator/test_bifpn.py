from __future__ import annotations

import torch

from hope_model.model.aggregator import BiFPN, FastNormalizedFusion, ScaleFusion


def test_fast_normalized_fusion_weights():
    f = FastNormalizedFusion(3, eps=0.0)
    with torch.no_grad():
        f.weight.copy_(torch.tensor([1.0, 3.0, -2.0]))  # relu drops the negative one
    assert torch.allclose(f.normalized_weights(), torch.tensor([0.25, 0.75, 0.0]))
    x = [torch.full((1, 1, 2, 2), v) for v in (4.0, 8.0, 100.0)]
    assert torch.allclose(f(x), torch.full((1, 1, 2, 2), 7.0))


def test_bifpn_keeps_every_level_shape_and_mixes_scales():
    torch.manual_seed(0)
    bifpn = BiFPN(8, 6, 2).eval()
    xs = [torch.zeros(1, 8, 64 // 2**i, 64 // 2**i) for i in range(6)]
    base = bifpn(xs)
    assert [y.shape for y in base] == [x.shape for x in xs]
    xs[-1] = torch.randn_like(xs[-1])  # change only the coarsest input
    changed = bifpn(xs)
    assert not torch.allclose(changed[0], base[0])  # the top-down path reaches the finest level


def test_scale_fusion_concatenates_encoders_and_adds_p6():
    fusion = ScaleFusion([[3, 4, 5, 6, 7], [1, 1, 1, 1, 1]], [[2, 4, 8, 16, 32]] * 2, 8)
    assert fusion.reductions == [2, 4, 8, 16, 32, 64]
    a = [torch.randn(1, c, 64 // 2**i, 64 // 2**i) for i, c in enumerate([3, 4, 5, 6, 7])]
    b = [torch.randn(1, 1, 64 // 2**i, 64 // 2**i) for i in range(5)]
    out = fusion([a, b])
    assert [tuple(o.shape) for o in out] == [(1, 8, 64 // 2**i, 64 // 2**i) for i in range(6)]
