"""Stacked BiFPN layers with EfficientDet's fast normalized fusion."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class FastNormalizedFusion(nn.Module):
    """sum_i w_i x_i / (eps + sum_j w_j) with w = relu(learned weights), EfficientDet eq. (3)."""

    def __init__(self, num_inputs: int, eps: float = 1e-4) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(num_inputs))
        self.eps = eps

    def normalized_weights(self) -> torch.Tensor:
        w = F.relu(self.weight)
        return w / (w.sum() + self.eps)

    def forward(self, xs: list[torch.Tensor]) -> torch.Tensor:
        w = self.normalized_weights()
        return sum(w[i] * x for i, x in enumerate(xs))


class SeparableConvBlock(nn.Module):
    """SiLU -> depthwise 3x3 -> pointwise 1x1 -> BN, as EfficientDet applies after each fusion."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.dw = nn.Conv2d(channels, channels, 3, padding=1, groups=channels, bias=False)
        self.pw = nn.Conv2d(channels, channels, 1, bias=False)
        self.bn = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.bn(self.pw(self.dw(F.silu(x))))


def _upsample(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, size=like.shape[-2:], mode="nearest")


def _downsample(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    y = F.max_pool2d(x, 3, stride=2, padding=1)
    return y if y.shape[-2:] == like.shape[-2:] else F.interpolate(y, size=like.shape[-2:], mode="nearest")


class BiFPNLayer(nn.Module):
    """One BiFPN layer over L levels of equal width, finest first: a top-down then a bottom-up pass."""

    def __init__(self, channels: int, num_levels: int) -> None:
        super().__init__()
        self.num_levels = num_levels
        self.td_fuse = nn.ModuleList(FastNormalizedFusion(2) for _ in range(num_levels - 1))
        self.td_conv = nn.ModuleList(SeparableConvBlock(channels) for _ in range(num_levels - 1))
        self.bu_fuse = nn.ModuleList(
            FastNormalizedFusion(3 if i < num_levels - 1 else 2) for i in range(1, num_levels)
        )
        self.bu_conv = nn.ModuleList(SeparableConvBlock(channels) for _ in range(num_levels - 1))

    def forward(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        n = self.num_levels
        td = list(xs)
        for i in range(n - 2, -1, -1):
            td[i] = self.td_conv[i](self.td_fuse[i]([xs[i], _upsample(td[i + 1], xs[i])]))
        out = [td[0]]
        for i in range(1, n):
            ins = [xs[i], td[i]] if i < n - 1 else [xs[i]]
            out.append(self.bu_conv[i - 1](self.bu_fuse[i - 1](ins + [_downsample(out[-1], xs[i])])))
        return out


class BiFPN(nn.Module):
    """`num_layers` stacked BiFPN layers; in and out: L maps [B, C, H_l, W_l], finest first."""

    def __init__(self, channels: int, num_levels: int, num_layers: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(BiFPNLayer(channels, num_levels) for _ in range(num_layers))

    def forward(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        for layer in self.layers:
            xs = layer(xs)
        return xs
