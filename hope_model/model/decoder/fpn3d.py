"""The 3D FPN across P2..P6: bottleneck stacks top-down, transposed bottlenecks unrolling time 1 -> K waypoints
(1 -> 2 -> 4 -> 8 for WOMD; 1 -> 3 -> 6 for Argoverse 2)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .bottleneck3d import BottleneckStack


def time_unroll_factors(num_steps: int) -> list[int]:
    """The factors the levels multiply T by, coarsest level first, from 1 to `num_steps`: its prime factors,
    largest first ([2, 2, 2] for 8 waypoints, [3, 2] for 6)."""
    if not isinstance(num_steps, int) or num_steps < 1:
        raise ValueError(f"num_steps must be an integer >= 1, got {num_steps!r}")
    factors, n, p = [], num_steps, 2
    while n > 1:
        while n % p == 0:
            factors.append(p)
            n //= p
        p += 1
    return sorted(factors, reverse=True)


class FPN3d(nn.Module):
    """Top-down over time-condensed maps P_2..P_L (finest first), giving float [B, C, num_steps, H_2, W_2].

    Level L (coarsest) starts with T = 1; the first levels from the top each multiply T by one of
    `time_unroll_factors(num_steps)` (each doubles it for 8 steps); after each level the volume is upsampled 2x in
    space and the next finer lateral (1x1 conv of P_l) is added at every step.
    """

    def __init__(self, in_channels: int, channels: int, num_levels: int, num_steps: int, groups: int, dilations):
        super().__init__()
        factors = time_unroll_factors(num_steps)
        if len(factors) > num_levels:
            raise ValueError(f"num_steps {num_steps} needs {len(factors)} time unrolls ({factors}), more than the "
                             f"{num_levels} levels")
        self.lateral = nn.ModuleList(nn.Conv2d(in_channels, channels, 1) for _ in range(num_levels))
        # stages[j] works at level L-1-j (coarsest first).
        self.stages = nn.ModuleList(
            BottleneckStack(channels, groups, tuple(dilations), unroll_time=j < len(factors),
                            time_factor=factors[j] if j < len(factors) else 2)
            for j in range(num_levels)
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
