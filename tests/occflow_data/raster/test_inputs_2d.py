"""Exact pixel values of the 98-channel input on tiny builder scenes, and sanity of a real scene."""

from __future__ import annotations

import numpy as np
import pytest
from occflow_testing.builders import (
    Agent,
    Light,
    crosswalk,
    make_scenario,
    one_vehicle_at,
    sdc,
    sdc_only,
    stop_sign,
    straight_lane,
    two_lanes_one_light,
    two_overlapping_agents,
)

from occflow_data.errors import ScenarioValidationError
from occflow_data.raster.config import RasterConfig
from occflow_data.raster.drawing import line_thickness_px
from occflow_data.raster.inputs_2d import rasterize_input_2d, render_input_layers
from occflow_data.scenario import MapKind, ObjectType, RoadgraphType, TrafficLightState
from occflow_data.schema import CHALLENGE, PAPER
from occflow_data.schema import channels as ch

CFG = RasterConfig()
PX = 1 / 3.2  # one challenge pixel in metres (two paper pixels)


def block(img: np.ndarray) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) inclusive bounds of the non-zero pixels, asserting they fill the rectangle."""
    rows, cols = np.nonzero(img)
    r0, r1, c0, c1 = rows.min(), rows.max(), cols.min(), cols.max()
    assert rows.size == (r1 - r0 + 1) * (c1 - c0 + 1), "non-zero pixels are not a full rectangle"
    return int(r0), int(r1), int(c0), int(c1)


@pytest.mark.parametrize(
    "grid, expected",
    [(CHALLENGE, (187, 197, 127, 129)), (PAPER, (502, 523, 382, 387))],
)
def test_sdc_box_covers_the_expected_block_centred_on_the_sdc(grid, expected):
    # 11 x 3 challenge pixels (22 x 6 paper pixels); the SDC faces up, so its length runs along the rows.
    x = rasterize_input_2d(sdc_only(length=11 * PX, width=3 * PX), grid, CFG)
    assert x.shape == (98, grid.input_size, grid.input_size) and x.dtype == np.float32
    for t in range(11):
        assert block(x[ch.VEHICLE_OCCUPANCY.start + t]) == expected
    r0, r1, c0, c1 = expected
    # The block is centred on the SDC pixel: challenge (192, 128); paper (512.5, 384.5) = a pixel corner.
    sdc_row = grid.sdc_frame_to_pixel()[1, 2]
    sdc_col = grid.sdc_frame_to_pixel()[0, 2]
    assert (r0 + r1) / 2 == sdc_row and (c0 + c1) / 2 == sdc_col
    assert np.unique(x[ch.VEHICLE_OCCUPANCY]).tolist() == [0.0, 1.0]
    assert not x[ch.PED_CYCLIST_OCCUPANCY].any()


@pytest.mark.parametrize("grid, scale", [(CHALLENGE, 1), (PAPER, 2)])
def test_vehicle_box_position_and_orientation(grid, scale):
    # World (10, 5) -> SDC frame (x', y') = (-5, 10) -> challenge cell (row 160, col 112).
    s = one_vehicle_at(10.0, 5.0, 0.0, length=11 * PX, width=5 * PX)
    occ = rasterize_input_2d(s, grid, CFG)[ch.VEHICLE_OCCUPANCY.start + 10]
    sdc_row = int(grid.sdc_frame_to_pixel()[1, 2])
    occ[sdc_row - 10 :, :] = 0  # drop the SDC's own 1 m box
    m, k = grid.margin * scale, scale
    # heading world +x = up: length along the rows
    assert block(occ) == (m + k * 155, m + k * 166 - 1, m + k * 110, m + k * 115 - 1)
    s = one_vehicle_at(10.0, 5.0, np.pi / 2, length=11 * PX, width=5 * PX)
    occ = rasterize_input_2d(s, grid, CFG)[ch.VEHICLE_OCCUPANCY.start + 10]
    occ[sdc_row - 10 :, :] = 0
    # heading world +y = left: length along the columns
    assert block(occ) == (m + k * 158, m + k * 163 - 1, m + k * 107, m + k * 118 - 1)


def test_velocity_along_the_sdc_heading_shows_as_positive_y_prime():
    s = make_scenario([sdc(length=11 * PX, width=3 * PX, vx=5.0, z=2.0), Agent(x=0.0, y=10.0, vy=-3.0, z=5.0)])
    x = rasterize_input_2d(s, CHALLENGE, CFG)
    t = 10
    own = x[ch.VEHICLE_OCCUPANCY.start + t].copy()
    own[:, :100] = 0  # the other vehicle is at x' = -10 m, i.e. col 96
    on = own > 0
    np.testing.assert_allclose(x[ch.VELOCITY_Y.start + t][on], 5.0)
    np.testing.assert_allclose(x[ch.VELOCITY_X.start + t][on], 0.0, atol=1e-6)
    np.testing.assert_allclose(x[ch.SPEED.start + t][on], 5.0)
    np.testing.assert_allclose(x[ch.Z.start + t][on], 0.0)  # z relative to the SDC's own z
    other = (x[ch.VEHICLE_OCCUPANCY.start + t] > 0) & ~on
    assert other.sum() > 0
    # world -y is the SDC's right (+x'); the vehicle 10 m to its left is at x' = -10
    np.testing.assert_allclose(x[ch.VELOCITY_X.start + t][other], 3.0)
    np.testing.assert_allclose(x[ch.VELOCITY_Y.start + t][other], 0.0, atol=1e-6)
    np.testing.assert_allclose(x[ch.Z.start + t][other], 3.0)
    assert abs(np.nonzero(other)[1].mean() - 96) < 0.5
    # attributes are zero off the agents
    off = x[ch.VEHICLE_OCCUPANCY.start + t] == 0
    assert not x[ch.VELOCITY_Y.start + t][off].any() and not x[ch.SPEED.start + t][off].any()


def test_overlap_rule_nearest_agent_wins_attribute_pixels():
    x = rasterize_input_2d(two_overlapping_agents(), PAPER, CFG)
    t = 10
    veh = x[ch.VEHICLE_OCCUPANCY.start + t] > 0
    ped = x[ch.PED_CYCLIST_OCCUPANCY.start + t] > 0
    veh[512 - 20 :, :] = False  # drop the SDC
    shared = veh & ped
    assert shared.sum() > 20 and (ped & ~veh).sum() == 0  # the pedestrian stands inside the vehicle's box
    z = x[ch.Z.start + t]
    assert np.all(z[shared] == 3.0)  # the pedestrian is nearer (9 m vs 10 m): it wins
    assert np.all(z[veh & ~ped] == 1.0)
    np.testing.assert_array_equal(x[ch.VELOCITY_Y.start + t][shared], np.float32(0.5))
    np.testing.assert_array_equal(x[ch.HEIGHT][shared], np.float32(1.8))
    np.testing.assert_array_equal(x[ch.LENGTH][veh & ~ped], np.float32(4.0))


def test_overlap_rule_equal_distance_higher_track_index_wins():
    # Same centre, crossed headings: exactly equal distances, the shared pixels are the cross's centre.
    a = Agent(x=10.0, y=0.0, yaw=0.0, length=4.0, width=2.0, z=1.0)
    b = Agent(x=10.0, y=0.0, yaw=np.pi / 2, length=4.0, width=2.0, z=2.0)
    for agents, winner_z in (([sdc(1.0, 1.0), a, b], 2.0), ([sdc(1.0, 1.0), b, a], 1.0)):
        x = rasterize_input_2d(make_scenario(agents), CHALLENGE, CFG)
        z = x[ch.Z.start + 10]
        # a (along the rows): rows 154..166, cols 125..131; b (across): rows 157..163, cols 122..134
        assert np.all(z[157:164, 125:132] == winner_z)
        assert np.all(z[154:157, 125:132] == 1.0) and np.all(z[164:167, 125:132] == 1.0)
        assert np.all(z[157:164, 122:125] == 2.0) and np.all(z[157:164, 132:135] == 2.0)
        assert (z[:180] != 0).sum() == 13 * 7 * 2 - 7 * 7


def test_box_size_comes_from_the_latest_valid_state_in_its_footprint():
    valid = np.zeros(91, bool)
    valid[:6] = True  # seen at steps 0..5 only, driving along +x at 1 m per step
    mover = Agent(x=np.arange(91) * 1.0 + 5.0, y=-10.0, length=4.0, width=2.0, height=1.7, valid=valid)
    x = rasterize_input_2d(make_scenario([sdc(1.0, 1.0), mover]), CHALLENGE, CFG)
    at5 = x[ch.VEHICLE_OCCUPANCY.start + 5] > 0
    at5[185:, :] = False
    assert at5.sum() > 0 and not x[ch.VEHICLE_OCCUPANCY.start + 6][:, 150:].any()
    size = x[ch.LENGTH] > 0
    size[185:, :] = False
    np.testing.assert_array_equal(size, at5)  # drawn where the agent was last seen (step 5)
    np.testing.assert_array_equal(x[ch.WIDTH][at5], np.float32(2.0))
    np.testing.assert_array_equal(x[ch.HEIGHT][at5], np.float32(1.7))


def test_other_and_unset_agents_are_not_drawn_and_cyclists_join_pedestrians():
    agents = [
        sdc(1.0, 1.0),
        Agent(x=10.0, y=0.0, object_type=ObjectType.OTHER),
        Agent(x=20.0, y=0.0, object_type=ObjectType.UNSET),
        Agent(x=0.0, y=10.0, length=1.5, width=0.6, object_type=ObjectType.CYCLIST, vx=4.0),
    ]
    layers = render_input_layers(make_scenario(agents), CHALLENGE, CFG)
    x = layers.input_2d
    assert not x[:69, :175, 110:150].any()  # nothing ahead of the SDC
    cyc = x[ch.PED_CYCLIST_OCCUPANCY.start + 10] > 0
    assert cyc.sum() > 0 and np.all(x[ch.VELOCITY_Y.start + 10][cyc] == 4.0)
    np.testing.assert_array_equal(layers.agent_occupancy[2, 10] > 0, cyc)
    assert not layers.agent_occupancy[1].any()


@pytest.mark.parametrize("grid", [CHALLENGE, PAPER])
def test_lane_channels_and_direction(grid):
    ahead = straight_lane((-20.0, 0.0), (40.0, 0.0), element_id=7)  # along world +x = up
    left = straight_lane((5.0, -30.0), (5.0, 30.0), element_id=9, rtype=RoadgraphType.LANE_FREEWAY)  # along world +y
    x = rasterize_input_2d(make_scenario([sdc(1.0, 1.0)], elements=[ahead]), grid, CFG)
    lane = x[ch.ROAD_TYPES.start + 1] > 0  # lane surface street
    np.testing.assert_array_equal(lane, x[ch.ROAD_ALL] > 0)
    np.testing.assert_array_equal(lane, x[ch.LANE_DIR_SIN] != 0)
    np.testing.assert_allclose(x[ch.LANE_DIR_SIN][lane], 1.0)
    np.testing.assert_allclose(x[ch.LANE_DIR_COS][lane], 0.0, atol=1e-6)
    # One pixel wide at the default 0.3 m (thickness 1), on the SDC's column
    cols = np.unique(np.nonzero(lane)[1])
    assert cols.tolist() == ([128] if grid is CHALLENGE else [385])  # paper: x' = 0 is a pixel corner, rounded up
    x = rasterize_input_2d(make_scenario([sdc(1.0, 1.0)], elements=[left]), grid, CFG)
    lane = x[ch.ROAD_TYPES.start + 0] > 0
    np.testing.assert_allclose(x[ch.LANE_DIR_COS][lane], -1.0)  # world +y is the SDC's left (-x')
    np.testing.assert_allclose(x[ch.LANE_DIR_SIN][lane], 0.0, atol=1e-6)


def test_line_width_follows_the_config():
    assert line_thickness_px(0.3, 3.2) == 1 and line_thickness_px(0.3, 6.4) == 1
    assert line_thickness_px(1.0, 3.2) == 2 and line_thickness_px(1.6, 3.2) == 3
    s = make_scenario([sdc(1.0, 1.0)], elements=[straight_lane((5.0, -30.0), (5.0, 30.0))])
    x = rasterize_input_2d(s, CHALLENGE, RasterConfig(line_width_m=1.0))
    rows = np.unique(np.nonzero(x[ch.ROAD_ALL][:, 20:230])[0])
    assert rows.tolist() == [175, 176, 177]  # y' = 5 m -> row 176; painted 3 px = 0.94 m


def test_traffic_light_lights_only_its_controlled_lane():
    x = rasterize_input_2d(two_lanes_one_light(TrafficLightState.STOP), CHALLENGE, CFG)
    lights = x[ch.TRAFFIC_LIGHTS]
    stop = ch.TRAFFIC_LIGHT_CHANNELS.index(TrafficLightState.STOP)
    assert not np.delete(lights, stop, axis=0).any()
    lit = lights[stop] > 0
    # lane 8 (world y = 10 -> x' = -10 -> col 96) only; lane 7 is on col 128
    assert np.unique(np.nonzero(lit)[1]).tolist() == [96]
    only8 = make_scenario([sdc()], elements=[straight_lane((-20.0, 10.0), (40.0, 10.0), element_id=8)])
    np.testing.assert_array_equal(lit, rasterize_input_2d(only8, CHALLENGE, CFG)[ch.ROAD_ALL] > 0)


def test_light_on_a_lane_missing_from_the_map_draws_nothing():
    s = make_scenario([sdc()], elements=[straight_lane()], lights=[Light(lane_id=12345, state=TrafficLightState.GO)])
    assert not rasterize_input_2d(s, CHALLENGE, CFG)[ch.TRAFFIC_LIGHTS].any()


def test_polygons_discs_and_road_groups():
    elements = [crosswalk(9.0, -3.0, 11.0, 3.0), stop_sign(20.0, 5.0), straight_lane(),
                ]
    layers = render_input_layers(make_scenario([sdc(1.0, 1.0)], elements=elements), CHALLENGE, CFG)
    x = layers.input_2d
    cw = x[ch.ROAD_TYPES.start + ch.ROAD_TYPE_CHANNELS.index(RoadgraphType.CROSSWALK)]
    # x in [9, 11] -> rows 192 - 3.2 * [9, 11] = [156.8, 163.2]; y in [-3, 3] -> cols [118.4, 137.6]
    r0, r1, c0, c1 = block(cw)
    assert (r0, r1) in ((157, 163), (156, 163), (157, 164)) and (c0, c1) in (
        (118, 138),
        (119, 137),
        (118, 137),
        (119, 138),
    )
    ss = x[ch.ROAD_TYPES.start + ch.ROAD_TYPE_CHANNELS.index(RoadgraphType.STOP_SIGN)] > 0
    rows, cols = np.nonzero(ss)
    assert abs(rows.mean() - (192 - 64)) < 0.5 and abs(cols.mean() - (128 - 16)) < 0.5
    assert 6 <= rows.max() - rows.min() + 1 <= 7  # 2 m disc = 6.4 px
    centre, edge, other = layers.road_groups > 0
    np.testing.assert_array_equal(other, (cw > 0) | ss)
    np.testing.assert_array_equal(centre, x[ch.ROAD_TYPES.start + 1] > 0)
    assert not edge.any()
    np.testing.assert_array_equal(x[ch.ROAD_ALL] > 0, centre | other)


def test_untyped_elements_only_in_road_all():
    from occflow_testing.builders import MapElement

    unknown_edge = MapElement(MapKind.ROAD_EDGE, RoadgraphType.UNKNOWN, np.array([[0.0, 8.0], [30.0, 8.0]]))
    layers = render_input_layers(make_scenario([sdc()], elements=[unknown_edge]), CHALLENGE, CFG)
    assert layers.input_2d[ch.ROAD_ALL].sum() > 50
    assert not layers.input_2d[ch.ROAD_TYPES].any()
    np.testing.assert_array_equal(layers.road_groups[1] > 0, layers.input_2d[ch.ROAD_ALL] > 0)


def test_bad_scenes_raise_naming_the_reason():
    valid = np.ones(91, bool)
    valid[10] = False
    with pytest.raises(ScenarioValidationError, match="no valid SDC"):
        rasterize_input_2d(make_scenario([sdc(valid=valid)]), CHALLENGE, CFG)
    xs = np.zeros(91)
    xs[3] = np.nan
    with pytest.raises(ScenarioValidationError, match="non-finite state of track 105 at step 3"):
        rasterize_input_2d(make_scenario([sdc(), Agent(x=xs, track_id=105)]), CHALLENGE, CFG)


def test_real_scene(scenario_file):
    from occflow_data.readers.womd import read_scenarios

    s = read_scenarios(scenario_file)[0]
    x = rasterize_input_2d(s, CHALLENGE, CFG)
    assert np.isfinite(x).all()
    # the SDC's cell is covered by a vehicle at every history step it is valid, with z = 0 there
    assert np.all(x[ch.VEHICLE_OCCUPANCY, 192, 128] == 1.0)
    assert x[ch.Z.start + 10, 192, 128] == 0.0 and np.abs(x[ch.Z, 192, 128]).max() < 0.01
    assert (x[ch.SPEED] >= 0).all() and (x[ch.LENGTH] >= 0).all()
    # speed is |v| wherever an agent is drawn
    occ = (x[ch.VEHICLE_OCCUPANCY] > 0) | (x[ch.PED_CYCLIST_OCCUPANCY] > 0)
    np.testing.assert_allclose(
        np.hypot(x[ch.VELOCITY_X], x[ch.VELOCITY_Y])[occ], x[ch.SPEED][occ], rtol=1e-4, atol=1e-4
    )
    assert not x[ch.Z][~occ].any()
    # map: lanes drawn, unit lane directions on them, lights at the current step
    lane = x[ch.LANE_DIR_COS] ** 2 + x[ch.LANE_DIR_SIN] ** 2
    np.testing.assert_allclose(lane[lane > 0], 1.0, rtol=1e-5)
    assert x[ch.ROAD_ALL].sum() > 5000 and x[ch.TRAFFIC_LIGHTS].sum() > 0
    assert np.all(x[ch.ROAD_TYPES].max(axis=0) <= x[ch.ROAD_ALL])
