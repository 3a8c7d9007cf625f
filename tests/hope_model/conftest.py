"""Synthetic model batches (until real shards are used): random sparse rasters, voxels and ground truth."""

from __future__ import annotations

import pytest
import torch

from occflow_data.schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES, INPUT_3D_TIME_STEPS
from occflow_data.schema.grids import NUM_WAYPOINTS, OUTPUT_SIZE, get_grid


def random_batch(grid: str, batch_size: int, seed: int = 0, voxels_per_sample: int = 64) -> dict[str, torch.Tensor]:
    """A batch in the collated layout: input_2d [B,98,H,W], input_3d_coords [N,4] (b,t,row,col), feats [N,6], gt_*."""
    g = torch.Generator().manual_seed(seed)
    size = get_grid(grid).input_size
    k, s = NUM_WAYPOINTS, OUTPUT_SIZE
    coords = []
    for b in range(batch_size):
        flat = torch.randperm(INPUT_3D_TIME_STEPS * size * size, generator=g)[:voxels_per_sample].sort().values
        t, rest = flat // (size * size), flat % (size * size)
        coords.append(torch.stack([torch.full_like(t, b), t, rest // size, rest % size], 1))
    coords = torch.cat(coords).int()
    return {
        "input_2d": (torch.rand(batch_size, len(INPUT_2D_CHANNELS), size, size, generator=g) < 0.05).float(),
        "input_3d_coords": coords,
        "input_3d_feats": torch.rand(coords.shape[0], len(INPUT_3D_FEATURES), generator=g),
        "gt_vehicles_observed_occupancy": (torch.rand(batch_size, k, s, s, generator=g) < 0.05).float(),
        "gt_vehicles_occluded_occupancy": (torch.rand(batch_size, k, s, s, generator=g) < 0.01).float(),
        "gt_vehicles_flow_origin_occupancy": (torch.rand(batch_size, k, s, s, generator=g) < 0.05).float(),
        "gt_vehicles_flow": torch.randn(batch_size, k, s, s, 2, generator=g) * 3,
    }


@pytest.fixture
def make_batch():
    """random_batch(grid, batch_size, seed=0, voxels_per_sample=64)."""
    return random_batch
