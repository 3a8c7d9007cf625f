"""The sparse T x H x W x 6 input (SPEC §5), built from the rasters input_2d already drew (no second drawing).

Features per voxel: vehicle, pedestrian, cyclist occupancy at step t (the same boxes as input_2d's occupancy
channels: vehicle voxels at t are exactly the non-zero pixels of input_2d channel t), then road centre (lanes),
road edge and all other road elements, the road repeated at every t. A voxel is stored when any feature is set.
"""

from __future__ import annotations

import numpy as np

from ..schema.grids import GridPreset
from ..schema.voxels import voxels_from_codes
from ..scenario import Scenario
from .config import RasterConfig
from .inputs_2d import InputLayers, render_input_layers
from ..memory import scratch

def input_3d_from_layers(layers: InputLayers) -> tuple[np.ndarray, np.ndarray]:
    """Sparse voxels of drawn input layers.

    Returns:
        coords: int32 [N, 3] (t, row, col), sorted by (t, row, col).
        feats: float32 [N, 6] 0/1 features in INPUT_3D_FEATURES order.
    """
    occ, road = layers.agent_occupancy, layers.road_groups
    num_steps = occ.shape[1]
    height, width = road.shape[-2:]
    if (height * width) % 8:
        raise ValueError(f"input grid of {height}x{width} pixels is not a whole number of 8-pixel words")
    # Feature bits of every pixel, worked on as 8-pixel uint64 words (each byte is 0/1, so shifts stay in-byte).
    road_w = road.reshape(road.shape[0], -1).view(np.uint64)
    occ_w = occ.reshape(occ.shape[0], num_steps, -1).view(np.uint64)
    road_code = road_w[0] << np.uint64(3)
    road_code |= road_w[1] << np.uint64(4)
    road_code |= road_w[2] << np.uint64(5)
    agent_code = np.left_shift(occ_w[1], np.uint64(1), out=scratch("input_3d.agent_code", occ_w.shape[1:], np.uint64))
    agent_code |= occ_w[0]
    shifted = np.empty_like(road_code)
    for t in range(num_steps):
        agent_code[t] |= np.left_shift(occ_w[2, t], np.uint64(2), out=shifted)

    # Pixels that hold a voxel at some step, in raster order, and their codes at every step.
    union = np.bitwise_or.reduce(agent_code, axis=0)
    union |= road_code
    set_words = np.flatnonzero(union != 0)  # nonzero() over bools is several times faster than over integers
    in_word = np.flatnonzero(union[set_words].view(np.uint8) != 0)
    pixels = (set_words[in_word >> 3] << 3) | (in_word & 7)
    codes = np.take(agent_code.view(np.uint8).reshape(num_steps, -1), pixels, axis=1)
    codes |= road_code.view(np.uint8)[pixels]
    return voxels_from_codes(codes, pixels, width)


def rasterize_input_3d(scenario: Scenario, grid: GridPreset, config: RasterConfig) -> tuple[np.ndarray, np.ndarray]:
    """The sparse 3D input of `scenario` on `grid`: coords int32 [N, 3] (t, row, col), feats float32 [N, 6]."""
    return input_3d_from_layers(render_input_layers(scenario, grid, config))
