"""Grouped, dilated 3D-conv bottlenecks (report Fig. 4): Conv3D-BN, and TConv3D-BN which multiplies T (doubles it,
or by another factor where the waypoint count needs it, e.g. 3 then 2 for Argoverse 2's 6 waypoints)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Bottleneck3d(nn.Module):
    """1x1x1 reduce -> grouped 3x3x3 (spatial dilation d) or transposed (f,3,3)/(f,1,1) -> 1x1x1 expand, + skip.

    In and out: float [B, C, T, H, W]; with `unroll_time` the output has f T steps (f = `time_factor`, 2 by default)
    and the skip is repeated in time (the report's temporal up-sample layer at the skip connection).
    """

    def __init__(self, channels: int, groups: int, dilation: int = 1, unroll_time: bool = False,
                 time_factor: int = 2) -> None:
        super().__init__()
        if time_factor < 2:
            raise ValueError(f"time_factor must be >= 2, got {time_factor}")
        mid = channels // 2
        d, f = dilation, time_factor
        self.unroll_time = unroll_time
        self.time_factor = f if unroll_time else 1
        self.reduce = nn.Sequential(nn.Conv3d(channels, mid, 1, bias=False), nn.BatchNorm3d(mid), nn.ReLU(inplace=True))
        if unroll_time:
            conv = nn.ConvTranspose3d(
                mid, mid, (f, 3, 3), stride=(f, 1, 1), padding=(0, d, d), dilation=(1, d, d), groups=groups, bias=False
            )
        else:
            conv = nn.Conv3d(mid, mid, 3, padding=(1, d, d), dilation=(1, d, d), groups=groups, bias=False)
        self.conv = nn.Sequential(conv, nn.BatchNorm3d(mid), nn.ReLU(inplace=True))
        self.expand = nn.Sequential(nn.Conv3d(mid, channels, 1, bias=False), nn.BatchNorm3d(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skip = x.repeat_interleave(self.time_factor, dim=2) if self.unroll_time else x  # [.., T, ..] -> [.., fT, ..]
        return F.relu(self.expand(self.conv(self.reduce(x))) + skip)


class BottleneckStack(nn.Module):
    """One bottleneck per dilation; the first one multiplies T by `time_factor` when `unroll_time`."""

    def __init__(self, channels: int, groups: int, dilations: tuple[int, ...], unroll_time: bool,
                 time_factor: int = 2) -> None:
        super().__init__()
        self.blocks = nn.Sequential(
            *(Bottleneck3d(channels, groups, d, unroll_time and i == 0, time_factor) for i, d in enumerate(dilations))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(x)
