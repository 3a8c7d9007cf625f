"""The sparse T x H x W x 6 input (SPEC §5), built from the rasters input_2d already drew (no second drawing).

Features per voxel: vehicle, pedestrian, cyclist occupancy at step t (the same boxes as input_2d's occupancy
channels: vehicle voxels at t are exactly the non-zero pixels of input_2d channel t), then road centre (lanes),
road edge and all other road elements, the road repeated at every t. A voxel is stored when any feature is set.
"""

from __future__ import annotations

import numpy as np

from ..schema.channels import INPUT_3D_FEATURES, INPUT_3D_TIME_STEPS
from ..schema.grids import GridPreset
from ..scenario import Scenario
from .config import RasterConfig
from .inputs_2d import InputLayers, render_input_layers

# Bit k of a voxel code is feature k; row c of the table holds the 6 features of code c.
_NUM_FEATURES = len(INPUT_3D_FEATURES)
_CODE_FEATURES = ((np.arange(1 << _NUM_FEATURES)[:, None] >> np.arange(_NUM_FEATURES)) & 1).astype(np.float32)


def input_3d_from_layers(layers: InputLayers) -> tuple[np.ndarray, np.ndarray]:
    """Sparse voxels of drawn input layers.

    Returns:
        coords: int32 [N, 3] (t, row, col), sorted by (t, row, col).
        feats: float32 [N, 6] 0/1 features in INPUT_3D_FEATURES order.
    """
    occ, road = layers.agent_occupancy, layers.road_groups
    height, width = road.shape[-2:]
    if (height * width) % 8:
        raise ValueError(f"input grid of {height}x{width} pixels is not a whole number of 8-pixel words")
    # Feature bits of every pixel, worked on as 8-pixel uint64 words (each byte is 0/1, so shifts stay in-byte).
    words = lambda a: a.reshape(-1).view(np.uint64)  # noqa: E731
    road_code = words(road[0]) << np.uint64(3) | words(road[1]) << np.uint64(4) | words(road[2]) << np.uint64(5)
    blocks_flat, blocks_code = [], []
    for t in range(INPUT_3D_TIME_STEPS):
        code = words(occ[1, t]) << np.uint64(1)
        code |= words(occ[0, t])
        code |= words(occ[2, t]) << np.uint64(2)
        code |= road_code
        set_words = np.flatnonzero(code)
        code_bytes = code[set_words].view(np.uint8).reshape(-1)
        sub = np.flatnonzero(code_bytes)
        blocks_flat.append((set_words[sub >> 3] * 8 + (sub & 7)).astype(np.int32))
        blocks_code.append(code_bytes[sub])
    counts = [len(b) for b in blocks_flat]
    flat = np.concatenate(blocks_flat)
    coords = np.empty((flat.size, 3), np.int32)
    coords[:, 0] = np.repeat(np.arange(INPUT_3D_TIME_STEPS, dtype=np.int32), counts)
    np.floor_divide(flat, width, out=coords[:, 1])
    np.remainder(flat, width, out=coords[:, 2])
    return coords, np.take(_CODE_FEATURES, np.concatenate(blocks_code), axis=0)


def rasterize_input_3d(scenario: Scenario, grid: GridPreset, config: RasterConfig) -> tuple[np.ndarray, np.ndarray]:
    """The sparse 3D input of `scenario` on `grid`: coords int32 [N, 3] (t, row, col), feats float32 [N, 6]."""
    return input_3d_from_layers(render_input_layers(scenario, grid, config))
