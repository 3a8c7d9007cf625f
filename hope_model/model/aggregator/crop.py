"""Crop multi-scale features to the output region (paper grid: the central 2/3, 80 m of 120 m; challenge: none)."""

from __future__ import annotations

import torch
from torch import nn

from occflow_data.schema.grids import GridPreset


def level_crops(grid: GridPreset, reductions: list[int]) -> list[tuple[int, int]]:
    """Per level of stride r, the rows/cols [start, stop) covering the output grid: grid.crop / r, exactly.

    Raises:
        ValueError: a crop edge or the input size is not a multiple of r (the crop would not be exact).
    """
    start, stop = grid.crop
    crops = []
    for r in reductions:
        if start % r or stop % r or grid.input_size % r:
            raise ValueError(
                f"grid {grid.name!r}: crop {grid.crop} of input {grid.input_size} is not a multiple of stride {r}"
            )
        crops.append((start // r, stop // r))
    return crops


class CentralCrop(nn.Module):
    """[B, C, H/r, W/r] per level -> [B, C, 256 s/r, 256 s/r], the part of each map inside the output grid."""

    def __init__(self, grid: GridPreset, reductions: list[int]) -> None:
        super().__init__()
        self.crops = level_crops(grid, reductions)
        self.sizes = [grid.input_size // r for r in reductions]

    def forward(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        out = []
        for x, (a, b), size in zip(xs, self.crops, self.sizes, strict=True):
            if x.shape[-2:] != (size, size):
                raise ValueError(f"feature map {tuple(x.shape)} is not {size}x{size}, the size the crop expects")
            out.append(x[..., a:b, a:b])
        return out
