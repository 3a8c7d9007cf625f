"""The sparse 3D input: exact voxels on tiny scenes and consistency with input_2d on real and synthetic ones."""

from __future__ import annotations

import numpy as np
import pytest
from occflow_testing.builders import Agent, MapElement, crosswalk, make_scenario, sdc, sdc_only, straight_lane

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.inputs_2d import render_input_layers
from occflow_data.raster.inputs_3d import input_3d_from_layers, rasterize_input_3d
from occflow_data.scenario import MapKind, ObjectType, RoadgraphType
from occflow_data.schema import CHALLENGE, PAPER
from occflow_data.schema import channels as ch

CFG = RasterConfig()
PX = 1 / 3.2


def dense(coords: np.ndarray, feats: np.ndarray, size: int) -> np.ndarray:
    """float32 [11, H, W, 6] from the sparse layout."""
    vol = np.zeros((11, size, size, 6), np.float32)
    vol[coords[:, 0], coords[:, 1], coords[:, 2]] = feats
    return vol


def check_consistent(layers, coords: np.ndarray, feats: np.ndarray) -> None:
    """3D voxels against the 2D rasters they come from."""
    x = layers.input_2d
    size = x.shape[-1]
    assert coords.dtype == np.int32 and feats.dtype == np.float32 and coords.shape[1] == 3 and feats.shape[1] == 6
    key = (coords[:, 0].astype(np.int64) * size + coords[:, 1]) * size + coords[:, 2]
    assert np.all(np.diff(key) > 0), "voxels must be unique and sorted by (t, row, col)"
    assert feats.any(axis=1).all() and set(np.unique(feats).tolist()) <= {0.0, 1.0}
    vol = dense(coords, feats, size)
    for t in range(11):
        np.testing.assert_array_equal(vol[t, ..., 0], x[ch.VEHICLE_OCCUPANCY.start + t])
        np.testing.assert_array_equal(np.maximum(vol[t, ..., 1], vol[t, ..., 2]), x[ch.PED_CYCLIST_OCCUPANCY.start + t])
        np.testing.assert_array_equal(vol[t, ..., 3:], np.moveaxis(layers.road_groups, 0, -1))
    np.testing.assert_array_equal(vol[0, ..., 3:].max(axis=-1), x[ch.ROAD_ALL])
    n_expected = sum(int((np.any(vol[t], axis=-1)).sum()) for t in range(11))
    assert len(coords) == n_expected


def test_sdc_only_voxels_exactly():
    coords, feats = rasterize_input_3d(sdc_only(length=11 * PX, width=3 * PX), CHALLENGE, CFG)
    assert len(coords) == 11 * 33
    np.testing.assert_array_equal(feats, np.tile(np.array([[1, 0, 0, 0, 0, 0]], np.float32), (11 * 33, 1)))
    rows, cols = np.meshgrid(np.arange(187, 198), np.arange(127, 130), indexing="ij")
    one_step = np.stack([rows.ravel(), cols.ravel()], 1)
    for t in range(11):
        np.testing.assert_array_equal(coords[coords[:, 0] == t][:, 1:], one_step)


def test_classes_and_road_groups_land_in_their_features():
    valid = np.zeros(91, bool)
    valid[8:] = True  # the pedestrian appears at step 8

    elements = [
        straight_lane(),
        MapElement(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY, np.array([[-20.0, -6.0], [40.0, -6.0]])),
        crosswalk(15.0, -3.0, 17.0, 3.0),
    ]
    agents = [
        sdc(),
        Agent(x=5.0, y=8.0, length=0.8, width=0.8, object_type=ObjectType.PEDESTRIAN, valid=valid),
        Agent(x=-5.0, y=8.0, length=1.8, width=0.7, object_type=ObjectType.CYCLIST),
    ]
    layers = render_input_layers(make_scenario(agents, elements=elements), PAPER, CFG)
    coords, feats = input_3d_from_layers(layers)
    check_consistent(layers, coords, feats)
    vol = dense(coords, feats, PAPER.input_size)
    assert vol[..., 1][:8].sum() == 0 and vol[10, ..., 1].sum() > 0  # pedestrian only from step 8 on
    assert vol[0, ..., 2].sum() > 0 and (vol[..., 1] * vol[..., 2]).sum() == 0
    assert vol[0, ..., 3].sum() > 0 and vol[0, ..., 4].sum() > 0 and vol[0, ..., 5].sum() > 0
    # road centre is the lane column (x' = 0), the edge 6 m to the right (x' = +6 m -> col 384.5 + 38.4)
    assert np.unique(np.nonzero(vol[3, ..., 3])[1]).tolist() == [385]
    assert np.unique(np.nonzero(vol[3, ..., 4])[1]).tolist() == [423]


def test_real_scene_consistent_with_input_2d(scenario_file):
    from occflow_data.readers.womd import read_scenarios

    s = read_scenarios(scenario_file)[0]
    layers = render_input_layers(s, CHALLENGE, CFG)
    coords, feats = input_3d_from_layers(layers)
    check_consistent(layers, coords, feats)
    assert feats[:, 0].sum() > 1000 and feats[:, 3].sum() > 0
    c2, f2 = rasterize_input_3d(s, CHALLENGE, CFG)
    np.testing.assert_array_equal(c2, coords)
    np.testing.assert_array_equal(f2, feats)


@pytest.mark.parametrize("grid", [CHALLENGE, PAPER])
def test_synthetic_scenes_consistent_with_input_2d(grid):
    from occflow_data.synth import generate_scenarios

    for s in generate_scenarios(2, seed=3):
        layers = render_input_layers(s, grid, CFG)
        check_consistent(layers, *input_3d_from_layers(layers))
