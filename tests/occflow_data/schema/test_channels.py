from occflow_data.schema import channels as ch


def test_channel_table_positions_match_spec():
    names = ch.INPUT_2D_CHANNELS
    assert len(names) == 98 and len(set(names)) == 98
    assert names[0] == "vehicle_occupancy_t0" and names[10] == "vehicle_occupancy_t10"
    assert names[11] == "ped_cyclist_occupancy_t0" and names[22] == "z_t0"
    assert names[33] == "velocity_x_t0" and names[44] == "velocity_y_t0" and names[55] == "speed_t0"
    assert names[66:69] == ("width", "height", "length")
    assert names[69] == "road_all" and names[70] == "road_lane_freeway" and names[86] == "road_driveway"
    assert names[87] == "traffic_light_unknown" and names[95] == "traffic_light_flashing_caution"
    assert names[96:] == ("lane_direction_cos", "lane_direction_sin")


def test_slices_cover_their_names():
    names = ch.INPUT_2D_CHANNELS
    assert all(n.startswith("speed_") for n in names[ch.SPEED])
    assert all(n.startswith("traffic_light_") for n in names[ch.TRAFFIC_LIGHTS])
    assert len(names[ch.ROAD]) == 29
    assert len(ch.INPUT_3D_FEATURES) == 6
