from __future__ import annotations

import pytest
import torch

from occflow_data.schema.grids import CHALLENGE, PAPER, GridPreset
from hope_model.model.aggregator import CentralCrop, level_crops

REDUCTIONS = [2, 4, 8, 16, 32, 64]


def test_paper_grid_keeps_the_central_two_thirds():
    assert level_crops(PAPER, REDUCTIONS) == [(64, 320), (32, 160), (16, 80), (8, 40), (4, 20), (2, 10)]
    crop = CentralCrop(PAPER, REDUCTIONS)
    maps = []
    for r in REDUCTIONS:
        n = 768 // r
        x = torch.full((2, 3, n, n), -1.0)  # marker outside the output region
        a, b = n // 6, n - n // 6
        x[..., a:b, a:b] = torch.randn(2, 3, b - a, b - a)
        maps.append(x)
    for x, y, r in zip(maps, crop(maps), REDUCTIONS):
        n = 768 // r
        assert y.shape[-1] == n * 2 // 3 == 512 // r  # 80 m of 120 m
        assert torch.equal(y, x[..., n // 6 : n - n // 6, n // 6 : n - n // 6])
        assert bool((y != -1.0).all())


def test_challenge_grid_is_not_cropped():
    crop = CentralCrop(CHALLENGE, REDUCTIONS)
    maps = [torch.randn(1, 2, 256 // r, 256 // r) for r in REDUCTIONS]
    assert all(torch.equal(a, b) for a, b in zip(maps, crop(maps)))


def test_inexact_crops_and_wrong_sizes_raise():
    with pytest.raises(ValueError, match="is not a multiple of stride"):
        level_crops(GridPreset("odd", 1, 8), REDUCTIONS)
    with pytest.raises(ValueError, match="is not 384x384"):
        CentralCrop(PAPER, [2])([torch.zeros(1, 1, 100, 100)])
