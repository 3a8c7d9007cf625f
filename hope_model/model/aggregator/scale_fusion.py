"""Per-scale fusion of the encoders' features: concatenate at each stride, then 1x1 conv + BN + SiLU."""

from __future__ import annotations

import torch
from torch import nn


def conv_bn_act(cin: int, cout: int, kernel: int = 1, stride: int = 1) -> nn.Sequential:
    """Conv2d (no bias) -> BatchNorm2d -> SiLU."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=False), nn.BatchNorm2d(cout), nn.SiLU()
    )


class ScaleFusion(nn.Module):
    """Fuse E encoders' C1..C5 into C1..C5 of `channels` width, plus P6 = conv3x3/2(C5): 6 maps, finest first."""

    def __init__(self, encoder_channels: list[list[int]], encoder_reductions: list[list[int]], channels: int) -> None:
        super().__init__()
        reds = {tuple(r) for r in encoder_reductions}
        if len(reds) != 1:
            raise ValueError(f"encoders disagree on feature strides: {encoder_reductions}")
        self.reductions = list(encoder_reductions[0]) + [2 * encoder_reductions[0][-1]]
        per_scale = [sum(ch[i] for ch in encoder_channels) for i in range(len(encoder_channels[0]))]
        self.fuse = nn.ModuleList(conv_bn_act(c, channels) for c in per_scale)
        self.p6 = conv_bn_act(channels, channels, 3, stride=2)

    def forward(self, features: list[list[torch.Tensor]]) -> list[torch.Tensor]:
        """features[e][i]: encoder e's map at scale i, [B, c_ei, H_i, W_i] -> 6 maps [B, channels, H_i, W_i]."""
        out = []
        for i, fuse in enumerate(self.fuse):
            maps = [f[i] for f in features]
            if len({m.shape[-2:] for m in maps}) != 1:
                raise ValueError(f"scale {i + 1}: encoder feature sizes differ: {[tuple(m.shape) for m in maps]}")
            out.append(fuse(torch.cat(maps, 1)))
        return out + [self.p6(out[-1])]
