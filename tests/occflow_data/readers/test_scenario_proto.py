"""Scenario proto -> canonical scenario on hand-built protos: type mapping, padding, unknown fields, zeroing."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.errors import RecordFormatError
from occflow_data.readers.protos import map_pb2, scenario_pb2
from occflow_data.readers.scenario_proto import roadgraph_type_of_feature, scenario_from_proto, scenario_to_proto
from occflow_data.scenario import MapKind

T = 3


def _state(track: scenario_pb2.Track, x: float, valid: bool = True) -> None:
    track.states.add(center_x=x, center_y=-x, center_z=0.5, length=4.5, width=2.0, height=1.5, heading=0.25,
                     velocity_x=1.5, velocity_y=-0.5, valid=valid)


def _points(n: int, base: float) -> list[map_pb2.MapPoint]:
    return [map_pb2.MapPoint(x=base + i, y=base - i, z=0.1 * i) for i in range(n)]


@pytest.fixture
def proto() -> scenario_pb2.Scenario:
    msg = scenario_pb2.Scenario(scenario_id="abc", current_time_index=1, sdc_track_index=1)
    msg.timestamps_seconds.extend([0.0, 0.1, 0.2])
    a = msg.tracks.add(id=7, object_type=scenario_pb2.Track.TYPE_PEDESTRIAN)
    for t in range(T):
        _state(a, 1.0 + t, valid=t != 2)
    b = msg.tracks.add(id=9, object_type=scenario_pb2.Track.TYPE_VEHICLE)
    for t in range(T):
        _state(b, 1e4 + 1e-9 * t)
    msg.objects_of_interest.append(9)
    msg.tracks_to_predict.add(track_index=0, difficulty=scenario_pb2.RequiredPrediction.LEVEL_2)
    f = msg.map_features.add(id=11)
    f.lane.type = map_pb2.LaneCenter.TYPE_BIKE_LANE
    f.lane.polyline.extend(_points(3, 10.0))
    f = msg.map_features.add(id=12)
    f.lane.type = map_pb2.LaneCenter.TYPE_UNDEFINED
    f.lane.polyline.extend(_points(2, 20.0))
    f = msg.map_features.add(id=13)
    f.road_line.type = map_pb2.RoadLine.TYPE_PASSING_DOUBLE_YELLOW
    f.road_line.polyline.extend(_points(2, 30.0))
    f = msg.map_features.add(id=14)
    f.road_edge.type = map_pb2.RoadEdge.TYPE_ROAD_EDGE_MEDIAN
    f.road_edge.polyline.extend(_points(4, 40.0))
    f = msg.map_features.add(id=15)
    f.stop_sign.lane.extend([11, 12])
    f.stop_sign.position.CopyFrom(map_pb2.MapPoint(x=5.0, y=6.0, z=7.0))
    for fid, kind in ((16, "crosswalk"), (17, "speed_bump"), (18, "driveway")):
        f = msg.map_features.add(id=fid)
        getattr(f, kind).polygon.extend(_points(4, float(fid)))
    msg.map_features.add(id=19)  # no oneof set
    for t, lanes in enumerate([(11, 12), (), (12,)]):
        d = msg.dynamic_map_states.add()
        for lane in lanes:
            d.lane_states.add(lane=lane, state=map_pb2.TrafficSignalLaneState.LANE_STATE_GO + (lane - 11),
                              stop_point=map_pb2.MapPoint(x=lane, y=t, z=1.0))
    return msg


def test_roadgraph_type_table():
    lane = [roadgraph_type_of_feature(MapKind.LANE, k) for k in range(4)]
    line = [roadgraph_type_of_feature(MapKind.ROAD_LINE, k) for k in range(9)]
    edge = [roadgraph_type_of_feature(MapKind.ROAD_EDGE, k) for k in range(3)]
    fixed = [roadgraph_type_of_feature(k, 0) for k in (MapKind.STOP_SIGN, MapKind.CROSSWALK, MapKind.SPEED_BUMP,
                                                       MapKind.DRIVEWAY, MapKind.UNKNOWN)]
    assert (lane, line, edge, fixed) == (
        [0, 1, 2, 3],
        [0, 6, 7, 8, 9, 10, 11, 12, 13],
        [0, 15, 16],
        [17, 18, 19, 20, 0],
    )


def test_tracks(proto: scenario_pb2.Scenario):
    s = scenario_from_proto(proto)
    s.validate()
    tr = s.tracks
    assert (s.scenario_id, s.current_time_index, s.sdc_index) == ("abc", 1, 1)
    assert tr.ids.tolist() == [7, 9] and tr.object_types.tolist() == [2, 1]
    assert tr.valid.tolist() == [[True, True, False], [True, True, True]]
    assert tr.x[0].tolist() == [1.0, 2.0, 0.0]  # invalid state zeroed
    assert tr.y[0].tolist() == [-1.0, -2.0, 0.0] and tr.length[0].tolist() == [4.5, 4.5, 0.0]
    assert tr.x[1].tolist() == [1e4, 1e4 + 1e-9, 1e4 + 2e-9]  # float64 kept
    assert tr.heading.dtype == np.float32 and tr.heading[1, 0] == np.float32(0.25)
    assert tr.velocity_x[1].tolist() == [1.5] * 3 and tr.velocity_y[1].tolist() == [-0.5] * 3
    assert s.tracks_to_predict.tolist() == [0] and s.difficulty.tolist() == [2]
    assert s.objects_of_interest.tolist() == [9]
    assert s.timestamps.tolist() == [0.0, 0.1, 0.2]


def test_map(proto: scenario_pb2.Scenario):
    m = scenario_from_proto(proto).map
    assert m.ids.tolist() == list(range(11, 20))
    assert m.kinds.tolist() == [1, 1, 2, 3, 4, 5, 6, 7, 0]
    assert m.types.tolist() == [3, 0, 13, 16, 17, 18, 19, 20, 0]
    assert np.diff(m.offsets).tolist() == [3, 2, 2, 4, 1, 4, 4, 4, 0]
    assert m.element(0).tolist() == [[10.0, 10.0, 0.0], [11.0, 9.0, 0.1], [12.0, 8.0, 0.2]]
    assert m.element(4).tolist() == [[5.0, 6.0, 7.0]]


def test_traffic_lights_padded_per_step(proto: scenario_pb2.Scenario):
    tl = scenario_from_proto(proto).traffic_lights
    assert tl.valid.tolist() == [[True, True], [False, False], [True, False]]
    assert tl.lane_ids.tolist() == [[11, 12], [0, 0], [12, 0]]
    assert tl.states.tolist() == [[6, 7], [0, 0], [7, 0]]
    assert tl.stop_points[2, 0].tolist() == [12.0, 2.0, 1.0] and tl.stop_points[1].tolist() == [[0.0] * 3] * 2


def test_unknown_fields_are_skipped(proto: scenario_pb2.Scenario):
    # Lidar (12), camera tokens (13) and an unknown varint field 100 at top level: all ignored.
    raw = proto.SerializeToString()
    extra = b"\x62\x05lidar" + b"\x6a\x03cam" + b"\xa0\x06\x07"
    parsed = scenario_pb2.Scenario.FromString(raw + extra)
    a, b = scenario_from_proto(parsed), scenario_from_proto(proto)
    np.testing.assert_array_equal(a.tracks.x, b.tracks.x)
    assert a.map.num_points == b.map.num_points and a.scenario_id == "abc"


def test_missing_sdc_and_mismatched_light_steps(proto: scenario_pb2.Scenario):
    proto.ClearField("sdc_track_index")
    assert scenario_from_proto(proto).sdc_index == -1
    proto.dynamic_map_states.add()
    with pytest.raises(RecordFormatError, match="4 dynamic map states for 3 timestamps"):
        scenario_from_proto(proto)


def test_to_proto_round_trip(proto: scenario_pb2.Scenario):
    s = scenario_from_proto(proto)
    again = scenario_from_proto(scenario_pb2.Scenario.FromString(scenario_to_proto(s).SerializeToString()))
    np.testing.assert_array_equal(again.tracks.x, s.tracks.x)
    np.testing.assert_array_equal(again.tracks.valid, s.tracks.valid)
    np.testing.assert_array_equal(again.map.types, s.map.types)
    np.testing.assert_array_equal(again.map.kinds, s.map.kinds)
    np.testing.assert_array_equal(again.map.points, s.map.points)
    np.testing.assert_array_equal(again.traffic_lights.states, s.traffic_lights.states)
    np.testing.assert_array_equal(again.traffic_lights.valid, s.traffic_lights.valid)
