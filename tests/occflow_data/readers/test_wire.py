"""The bulk decoders give exactly what protobuf's message objects give, and refuse anything irregular."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from occflow_data.readers import scenario_proto
from occflow_data.readers.protos import map_pb2, scenario_pb2
from occflow_data.readers.tfrecord import iter_records
from occflow_data.readers.wire import decode_fixed_fields, decode_points, skip_fields_below, split_submessages

STATE_FIELDS = scenario_proto._STATE_WIRE


def _states_buffer(states: list[scenario_pb2.ObjectState]) -> bytes:
    track = scenario_pb2.Track()
    track.states.extend(states)
    return track.SerializeToString()


def test_states_with_any_subset_of_fields():
    full = scenario_pb2.ObjectState(center_x=1.25, center_y=-2.5, center_z=1e5 + 1e-7, length=4.5, width=2.0,
                                    height=1.5, heading=-0.3, velocity_x=0.1, velocity_y=-0.2, valid=True)
    short = scenario_pb2.ObjectState(center_z=-3.0, valid=False)  # what WOMD stores for most invalid states
    empty = scenario_pb2.ObjectState()
    buf = _states_buffer([full, short, empty, full])
    cols = decode_fixed_fields(buf, *split_submessages(buf, 3), STATE_FIELDS)
    assert cols["center_x"].tolist() == [1.25, 0.0, 0.0, 1.25]
    assert cols["center_z"].tolist() == [1e5 + 1e-7, -3.0, 0.0, 1e5 + 1e-7]
    assert cols["heading"].dtype == np.float32 and cols["heading"].tolist() == [np.float32(-0.3), 0, 0,
                                                                                 np.float32(-0.3)]
    assert cols["valid"].tolist() == [True, False, False, True]


def test_irregular_bytes_are_refused():
    good = _states_buffer([scenario_pb2.ObjectState(center_x=1.0, valid=True)])
    assert decode_fixed_fields(good, *split_submessages(good, 3), STATE_FIELDS) is not None
    body = bytes([0x58, 0x01, 0x11]) + np.float64(1.0).tobytes()  # valid before center_x: out of order
    odd = bytes([0x1A, len(body)]) + body
    assert decode_fixed_fields(odd, *split_submessages(odd, 3), STATE_FIELDS) is None
    unknown = bytes([0x1A, 3, 0xA0, 0x06, 0x07])  # an unknown varint field 100
    assert decode_fixed_fields(unknown, *split_submessages(unknown, 3), STATE_FIELDS) is None
    assert split_submessages(good + b"\x08\x01", 3) is None  # a field other than 3
    assert split_submessages(good[:-1], 3) is None  # truncated
    assert skip_fields_below(b"\x08\x96\x01\x10\x02\x1a\x00", 3) == 5
    assert skip_fields_below(b"\x08", 3) is None


def test_points():
    lane = map_pb2.LaneCenter(type=2, speed_limit_mph=25.0, interpolating=True)
    lane.polyline.extend([map_pb2.MapPoint(x=i + 0.5, y=-i, z=1e-3 * i) for i in range(5)])
    lane.entry_lanes.extend([4, 5])
    raw = lane.SerializeToString()
    pos = skip_fields_below(raw, 8)
    got = decode_points(raw[pos : pos + 5 * 29], np.full(5, 8))
    assert got.tolist() == [[i + 0.5, -i, 1e-3 * i] for i in range(5)]
    assert decode_points(raw[pos : pos + 5 * 29], np.full(5, 2)) is None  # wrong field number
    partial = map_pb2.RoadLine()
    partial.polyline.add(x=1.0, y=2.0)  # no z: another layout
    raw = partial.SerializeToString()
    assert decode_points(raw[skip_fields_below(raw, 2) :], np.full(1, 2)) is None


def test_real_scenario_bulk_equals_objects(scenario_file: Path):
    msg = scenario_pb2.Scenario.FromString(next(iter_records(scenario_file)).data)
    bulk = scenario_proto._state_values_bulk(msg.tracks)
    objects = scenario_proto._state_values_objects(msg.tracks)
    assert bulk is not None
    for name, values in objects.items():
        np.testing.assert_array_equal(bulk[name].astype(np.float64), values, err_msg=name)
    bodies = [getattr(f, f.WhichOneof("feature_data")) for f in msg.map_features]
    attrs = [scenario_proto._FEATURE_KINDS[f.WhichOneof("feature_data")][1] for f in msg.map_features]
    counts = [len(getattr(b, a)) if a else 0 for b, a in zip(bodies, attrs)]
    pts = scenario_proto._points_bulk(bodies, attrs, counts)
    want = [(p.x, p.y, p.z) for b, a in zip(bodies, attrs) if a for p in getattr(b, a)]
    assert pts is not None and pts.tolist() == [list(p) for p in want]


def test_fallback_gives_the_same_scenario(scenario_file: Path):
    raw = next(iter_records(scenario_file)).data
    msg = scenario_pb2.Scenario.FromString(raw)
    want = scenario_proto.scenario_from_proto(msg)
    # An unknown field inside one state and a point without z force both fallbacks.
    state = msg.tracks[5].states[7]
    state.MergeFromString(b"\xa0\x06\x07")
    lane = next(f.lane for f in msg.map_features if f.HasField("lane"))
    lane.polyline[0].ClearField("z")
    assert scenario_proto._state_values_bulk(msg.tracks) is None
    got = scenario_proto.scenario_from_proto(msg)
    for name in ("x", "y", "z", "length", "heading", "velocity_y", "valid"):
        np.testing.assert_array_equal(getattr(got.tracks, name), getattr(want.tracks, name), err_msg=name)
    e = int(np.flatnonzero(want.map.kinds == 1)[0])
    expect = want.map.points.copy()
    expect[want.map.offsets[e], 2] = 0.0
    np.testing.assert_array_equal(got.map.points, expect)


@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_bulk_equals_objects(seed: int):
    from occflow_data.synth import generate_scenario

    msg = scenario_proto.scenario_to_proto(generate_scenario(seed, 0))
    msg = scenario_pb2.Scenario.FromString(msg.SerializeToString())
    bulk = scenario_proto._state_values_bulk(msg.tracks)
    assert bulk is not None
    for name, values in scenario_proto._state_values_objects(msg.tracks).items():
        np.testing.assert_array_equal(bulk[name].astype(np.float64), values, err_msg=name)


def test_split_by_doubling_matches_the_loop():
    from occflow_data.readers.wire import _split_loop

    rng = np.random.default_rng(0)
    bodies = [rng.integers(0, 256, size=int(n), dtype=np.uint8).tobytes() for n in rng.integers(0, 120, 300)]
    buf = b"".join(bytes([0x1A, len(b)]) + b for b in bodies)  # random payloads are full of 0x1a bytes
    got, want = split_submessages(buf, 3), _split_loop(buf, 0x1A)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert [buf[s:e] for s, e in zip(*got)] == bodies
    long = b"\x1a\x90\x01" + bytes(144) + b"\x1a\x02ab"  # a two-byte length takes the loop
    assert [x.tolist() for x in split_submessages(long, 3)] == [[3, 149], [147, 151]]
    assert split_submessages(buf + b"\x1a\x05ab", 3) is None  # the last frame runs past the end


def test_drop_fields_keeps_the_declared_ones_in_order():
    from occflow_data.readers.wire import drop_fields

    msg = scenario_pb2.Scenario(scenario_id="abc", current_time_index=10, sdc_track_index=1)
    msg.timestamps_seconds.extend([0.0, 0.1])
    msg.tracks.add(id=7).states.add(center_x=1.0, valid=True)
    plain = msg.SerializeToString()
    keep = scenario_proto.SCENARIO_FIELDS
    assert drop_fields(plain, keep) is plain  # nothing to drop: no copy
    sensor = b"\x62\x05hello" + b"\x6a\x03\x08\x01\x10" + b"\x70\x96\x01" + b"\x79" + bytes(8) + b"\x7d" + bytes(4)
    mixed = sensor[:7] + plain + sensor[7:]  # field 12 in front; 13 (LEN), 14 (varint), 15 (fixed64/32) behind
    assert drop_fields(mixed, keep) == plain
    assert scenario_pb2.Scenario.FromString(drop_fields(mixed, keep)) == msg
    assert drop_fields(plain + b"\x62\x09abc", keep) is None  # a length running past the end
    assert drop_fields(plain + b"\x63", keep) is None  # wire type 3 (groups) is not WOMD's


def test_every_field_walk_is_the_one_walker():
    from occflow_data.readers.wire import Malformed, count_fields, field_bodies, iter_fields

    buf = b"\x08\x96\x01" + b"\x12\x03abc" + b"\x19" + bytes(8) + b"\x25" + bytes(4) + b"\x12\x00"
    assert list(iter_fields(buf)) == [(1, 0, 0, 1, 3), (2, 2, 3, 5, 8), (3, 1, 8, 9, 17), (4, 5, 17, 18, 22),
                                      (2, 2, 22, 24, 24)]
    assert [bytes(b) for b in field_bodies(buf, frozenset({2, 3}))[2]] == [b"abc", b""]
    assert field_bodies(buf, frozenset({3}))[3] == []  # a fixed64 field has no body
    assert count_fields(buf, {2: 5}, 10) == ({2: 2}, None)
    assert count_fields(buf, {2: 1}, 10) == ({2: 2}, 2)  # stops at the field that passes its limit
    assert count_fields(buf, {}, 3) == ({}, -1)
    for bad in (buf[:-1] + b"\x12\x05ab", b"\x0b", b"\x08\x96"):  # past the end, wire type 3, a cut varint
        with pytest.raises(Malformed):
            list(iter_fields(bad))
        assert field_bodies(bad, frozenset({2})) is None
