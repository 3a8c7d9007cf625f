"""The 3D FPN across P2..P6: bottleneck stacks top-down, transposed bottlenecks unrolling time 1 -> 2 -> 4 -> 8."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .bottleneck3d import BottleneckStack


class FPN3d(nn.Module):
    """Top-down over time-condensed maps P_2..P_L (finest first), giving float [B, C, num_steps, H_2, W_2].

    Level L (coarsest) starts with T = 1; the first log2(num_steps) levels from the top each double T; after each
    level the volume is upsampled 2x in space and the next finer lateral (1x1 conv of P_l) is added at every step.
    """

    def __init__(self, in_channels: int, channels: int, num_levels: int, num_steps: int, groups: int, dilations):
        super().__init__()
        doublings = int(math.log2(num_steps))
        if 2**doublings != num_steps or doublings > num_levels:
            raise ValueError(f"num_steps {num_steps} must be a power of 2 reachable in {num_levels} levels")
        self.lateral = nn.ModuleList(nn.Conv2d(in_channels, channels, 1) for _ in range(num_levels))
        # stages[j] works at level L-1-j (coarsest first).
        self.stages = nn.ModuleList(
            BottleneckStack(channels, groups, tuple(dilations), unroll_time=j < doublings) for j in range(num_levels)
        )

    def forward(self, ps: list[torch.Tensor]) -> torch.Tensor:
        lats = [lat(p) for lat, p in zip(self.lateral, ps)]  # [B, C, H_l, W_l], finest first
        # [B, C, H, W] -> [B, C, 1, H, W]; channels-last 3D runs the small-channel 3D convs several times faster on CPU
        x = lats[-1][:, :, None].contiguous(memory_format=torch.channels_last_3d)
        for j, stage in enumerate(self.stages):
            x = stage(x)
            level = len(lats) - 1 - j
            if level > 0:
                finer = lats[level - 1]
                x = F.interpolate(x, size=(x.shape[2], *finer.shape[-2:]), mode="nearest")
                x = x + finer[:, :, None]  # lateral broadcast over T
        return x
