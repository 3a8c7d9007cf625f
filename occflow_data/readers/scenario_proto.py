"""Scenario proto <-> canonical Scenario (SPEC §1).

Reading keeps x, y, z (and map points) as float64 and the other state values as float32. Values of invalid
states are set to 0 (the valid mask is the only truth; WOMD fills them with interpolated or stale numbers), so a
scene reads the same from either record format. Map features become MapElements with kinds and roadgraph types
of SPEC §1; dynamic map states become TrafficLights [T, L] padded to the largest number of lanes in a step.
States and map points are decoded in bulk from their bytes (wire.py), falling back to the message objects.
Top-level fields this reader does not declare (the lidar 12 and camera tokens 13 of WOMD v1.2+, anything newer)
are cut from the record's bytes before protobuf sees them (`parse_scenario`), so they are never decoded or kept.
"""

from __future__ import annotations

import numpy as np

from ..errors import RecordFormatError
from ..scenario.scenario import MapElements, Scenario, SourceRef, TrafficLights, Tracks
from ..scenario.types import MapKind, RoadgraphType
from .limits import LIMITS
from .protos import map_pb2, scenario_pb2
from .wire import (
    POINT_BYTES, decode_fixed_fields, decode_points, drop_fields, field_bodies, skip_fields_below, split_submessages,
)

_STATE_FIELDS = (
    "center_x", "center_y", "center_z", "length", "width", "height", "heading", "velocity_x", "velocity_y", "valid"
)
_FLOAT32_FIELDS = ("length", "width", "height", "heading", "velocity_x", "velocity_y")
_STATE_WIRE = [(name, i + 2, "<f8" if i < 3 else "<f4") for i, name in enumerate(_STATE_FIELDS[:-1])] + [
    ("valid", 11, "bool")
]
_TRACK_STATES_FIELD = 3
_MAX_OBJECT_TYPE = 4  # TYPE_OTHER; any other value (an open enum read elsewhere) reads as unset, as in tf.Example
_SCENARIO_TRACKS_FIELD = 2
_SCENARIO_MAP_FIELD = 8
_FEATURE_BODY_FIELDS = frozenset(range(3, 11))  # the MapFeature oneof
SCENARIO_FIELDS = frozenset(f.number for f in scenario_pb2.Scenario.DESCRIPTOR.fields)

# MapFeature oneof name -> (MapKind, attribute holding the points).
_FEATURE_KINDS = {
    "lane": (MapKind.LANE, "polyline"),
    "road_line": (MapKind.ROAD_LINE, "polyline"),
    "road_edge": (MapKind.ROAD_EDGE, "polyline"),
    "stop_sign": (MapKind.STOP_SIGN, None),
    "crosswalk": (MapKind.CROSSWALK, "polygon"),
    "speed_bump": (MapKind.SPEED_BUMP, "polygon"),
    "driveway": (MapKind.DRIVEWAY, "polygon"),
}
_POINTS_FIELD = {  # field number of the points in each message type
    ("polyline", "LaneCenter"): map_pb2.LaneCenter.POLYLINE_FIELD_NUMBER,
    ("polyline", "RoadLine"): map_pb2.RoadLine.POLYLINE_FIELD_NUMBER,
    ("polyline", "RoadEdge"): map_pb2.RoadEdge.POLYLINE_FIELD_NUMBER,
    ("polygon", "Crosswalk"): map_pb2.Crosswalk.POLYGON_FIELD_NUMBER,
    ("polygon", "SpeedBump"): map_pb2.SpeedBump.POLYGON_FIELD_NUMBER,
    ("polygon", "Driveway"): map_pb2.Driveway.POLYGON_FIELD_NUMBER,
}
_KIND_ONEOF = {kind: name for name, (kind, _) in _FEATURE_KINDS.items()}
_FIXED_TYPES = {
    MapKind.STOP_SIGN: RoadgraphType.STOP_SIGN,
    MapKind.CROSSWALK: RoadgraphType.CROSSWALK,
    MapKind.SPEED_BUMP: RoadgraphType.SPEED_BUMP,
    MapKind.DRIVEWAY: RoadgraphType.DRIVEWAY,
}


def roadgraph_type_of_feature(kind: MapKind, proto_type: int) -> int:
    """The SPEC §1 roadgraph type id of a map feature given its kind and its proto `type` enum value (0 = none)."""
    if kind == MapKind.LANE:
        return proto_type if 1 <= proto_type <= 3 else 0
    if kind == MapKind.ROAD_LINE:
        return proto_type + 5 if 1 <= proto_type <= 8 else 0
    if kind == MapKind.ROAD_EDGE:
        return proto_type + 14 if proto_type in (1, 2) else 0
    return int(_FIXED_TYPES.get(kind, 0))


def proto_type_of_roadgraph_type(kind: MapKind, rg_type: int) -> int:
    """Inverse of `roadgraph_type_of_feature` for the kinds whose proto carries a type enum."""
    if kind == MapKind.LANE:
        return rg_type if 1 <= rg_type <= 3 else 0
    if kind == MapKind.ROAD_LINE:
        return rg_type - 5 if 6 <= rg_type <= 13 else 0
    if kind == MapKind.ROAD_EDGE:
        return rg_type - 14 if rg_type in (15, 16) else 0
    return 0


def _state_values_bulk(tracks, serialized: list | None = None) -> dict[str, np.ndarray] | None:
    """All tracks' states decoded from their serialized bytes (see wire.py); None if they hold anything else.

    `serialized` are the tracks' bytes as found in the record (else they are serialized again).
    """
    blocks = []
    for i, tr in enumerate(tracks):
        raw = serialized[i] if serialized is not None else tr.SerializeToString()
        pos = skip_fields_below(raw, _TRACK_STATES_FIELD)
        if pos is None:
            return None
        blocks.append(raw[pos:])
    buf = b"".join(blocks)
    bodies = split_submessages(buf, _TRACK_STATES_FIELD)
    return None if bodies is None else decode_fixed_fields(buf, *bodies, _STATE_WIRE)


def _state_values_objects(tracks) -> dict[str, np.ndarray]:
    """The same through protobuf's message objects (any encoding)."""
    rows = [
        (q.center_x, q.center_y, q.center_z, q.length, q.width, q.height, q.heading, q.velocity_x, q.velocity_y,
         q.valid)
        for tr in tracks
        for q in tr.states
    ]
    values = np.array(rows, dtype=np.float64).reshape(-1, len(_STATE_FIELDS))
    return {name: values[:, i] for i, name in enumerate(_STATE_FIELDS)}


def tracks_from_proto(tracks, num_steps: int, serialized: list | None = None) -> Tracks:
    """Canonical Tracks from the repeated `Scenario.tracks` field; every track must have `num_steps` states.

    `serialized`: optional bytes of each track as stored in the record, to skip serializing them again.
    """
    if len(tracks) > LIMITS.tracks:
        raise RecordFormatError(f"{len(tracks)} tracks, more than the limit of {LIMITS.tracks}")
    if len(tracks) * num_steps > LIMITS.states:
        raise RecordFormatError(f"{len(tracks)} tracks x {num_steps} steps of states, more than the limit of "
                                f"{LIMITS.states} states")
    counts = [len(tr.states) for tr in tracks]
    bad = [i for i, c in enumerate(counts) if c != num_steps]
    if bad:
        raise RecordFormatError(
            f"track {bad[0]} (id {tracks[bad[0]].id}) has {counts[bad[0]]} states, expected {num_steps} "
            f"(one per timestamp); {len(bad)} track(s) disagree"
        )
    a = len(counts)
    cols = _state_values_bulk(tracks, serialized) if a else None
    if cols is None or cols["valid"].shape[0] != a * num_steps:
        cols = _state_values_objects(tracks)
    valid = cols["valid"].reshape(a, num_steps) != 0

    def column(name: str, dtype) -> np.ndarray:
        v = cols[name].reshape(a, num_steps).astype(dtype)  # float32 values are exact in float64 and back
        v[~valid] = 0
        return v

    return Tracks(
        ids=np.array([tr.id for tr in tracks], dtype=np.int64),
        object_types=np.array([t if 0 <= t <= _MAX_OBJECT_TYPE else 0 for t in (tr.object_type for tr in tracks)],
                              dtype=np.int8),
        x=column("center_x", np.float64),
        y=column("center_y", np.float64),
        z=column("center_z", np.float64),
        **{name: column(name, np.float32) for name in _FLOAT32_FIELDS},
        valid=valid,
    )


def _points_bulk(
    bodies: list, attrs: list[str | None], counts: list[int], serialized: list | None = None
) -> np.ndarray | None:
    """All polyline/polygon points decoded from the features' serialized bytes (see wire.py), or None.

    `serialized` are the oneof bodies' bytes as found in the record (else they are serialized again).
    """
    blocks, numbers, sizes = [], [], []
    for i, (body, attr, n) in enumerate(zip(bodies, attrs, counts)):
        if attr is None or n == 0:
            continue
        number = _POINTS_FIELD[attr, type(body).__name__]
        raw = serialized[i] if serialized is not None else body.SerializeToString()
        if raw is None:
            return None
        pos = skip_fields_below(raw, number)
        if pos is None:
            return None
        blocks.append(raw[pos : pos + n * POINT_BYTES])
        numbers.append(number)
        sizes.append(n)
    if not blocks:
        return np.zeros((0, 3), np.float64)
    return decode_points(b"".join(blocks), np.repeat(np.array(numbers, np.int64), sizes))


def _oneof_bytes(serialized: list) -> list | None:
    """The bytes of each serialized MapFeature's oneof body (None where it has none); None if ambiguous."""
    out = []
    for raw in serialized:
        fields = field_bodies(raw, _FEATURE_BODY_FIELDS)
        if fields is None:
            return None
        found = [b for bodies in fields.values() for b in bodies]
        if len(found) > 1:  # several oneof members on the wire: leave the "last one wins" rule to protobuf
            return None
        out.append(found[0] if found else None)
    return out


def map_from_proto(features, serialized: list | None = None) -> MapElements:
    """Canonical MapElements from the repeated `Scenario.map_features` field (a stop sign is its position).

    `serialized`: optional bytes of each feature as stored in the record, to skip serializing them again.
    """
    if len(features) > LIMITS.map_features:
        raise RecordFormatError(f"{len(features)} map features, more than the limit of {LIMITS.map_features}")
    ids, kinds, types, counts, bodies, attrs = [], [], [], [], [], []
    for f in features:
        which = f.WhichOneof("feature_data")
        kind, attr = _FEATURE_KINDS.get(which, (MapKind.UNKNOWN, None))
        body = getattr(f, which) if which else None
        if attr is not None:
            n = len(getattr(body, attr))
        else:
            n = int(kind == MapKind.STOP_SIGN and body.HasField("position"))
        ids.append(f.id)
        kinds.append(int(kind))
        types.append(roadgraph_type_of_feature(kind, getattr(body, "type", 0) if body is not None else 0))
        counts.append(n)
        bodies.append(body)
        attrs.append(attr)
    if sum(counts) > LIMITS.map_points:
        raise RecordFormatError(f"{sum(counts)} map points, more than the limit of {LIMITS.map_points}")
    offsets = np.zeros(len(ids) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    stop_signs = [e for e, (k, n) in enumerate(zip(kinds, counts)) if k == MapKind.STOP_SIGN and n]
    oneof_bytes = _oneof_bytes(serialized) if serialized is not None and len(serialized) == len(bodies) else None
    polys = _points_bulk(bodies, attrs, counts, oneof_bytes)
    if polys is None:  # any other encoding: read every point through the message objects
        polys = np.array(
            [c for body, attr in zip(bodies, attrs) if attr for p in getattr(body, attr) for c in (p.x, p.y, p.z)],
            dtype=np.float64,
        ).reshape(-1, 3)
    points = np.zeros((int(offsets[-1]), 3), np.float64)
    is_poly = np.repeat(np.array([a is not None for a in attrs], dtype=bool), counts)
    points[is_poly] = polys
    for e in stop_signs:
        pos = bodies[e].position
        points[offsets[e]] = (pos.x, pos.y, pos.z)
    return MapElements(
        ids=np.array(ids, dtype=np.int64),
        kinds=np.array(kinds, dtype=np.int8),
        types=np.array(types, dtype=np.int16),
        offsets=offsets,
        points=points,
    )


def traffic_lights_from_proto(dynamic_map_states, num_steps: int) -> TrafficLights:
    """Canonical TrafficLights [T, L] from `Scenario.dynamic_map_states` (one per step, or none at all)."""
    if len(dynamic_map_states) == 0:
        return TrafficLights.empty(num_steps)
    if len(dynamic_map_states) != num_steps:
        raise RecordFormatError(
            f"{len(dynamic_map_states)} dynamic map states for {num_steps} timestamps (need one per step or none)"
        )
    counts = np.array([len(d.lane_states) for d in dynamic_map_states], dtype=np.int64)
    slots = int(counts.max(initial=0))
    if slots > LIMITS.light_slots:
        step = int(np.argmax(counts))
        raise RecordFormatError(f"dynamic map state {step} holds {slots} lane states, more than the limit of "
                                f"{LIMITS.light_slots}")
    rows = [
        (ls.lane, ls.state, ls.stop_point.x, ls.stop_point.y, ls.stop_point.z)
        for d in dynamic_map_states
        for ls in d.lane_states
    ]
    flat = np.array(rows, dtype=np.float64).reshape(-1, 5)
    lanes = np.array([ls.lane for d in dynamic_map_states for ls in d.lane_states], dtype=np.int64)
    valid = np.arange(slots)[None, :] < counts[:, None]
    lane_ids = np.zeros((num_steps, slots), np.int64)
    states = np.zeros((num_steps, slots), np.int8)
    stop_points = np.zeros((num_steps, slots, 3), np.float64)
    lane_ids[valid] = lanes
    states[valid] = flat[:, 1].astype(np.int8)
    stop_points[valid] = flat[:, 2:5]
    return TrafficLights(lane_ids=lane_ids, states=states, stop_points=stop_points, valid=valid)


def parse_scenario(data: bytes) -> tuple[scenario_pb2.Scenario, bytes]:
    """Parse a Scenario record without its undeclared top-level fields (lidar, camera tokens, ...).

    Returns:
        The message and the bytes it was parsed from (`data` itself when it holds no such field).

    Raises:
        DecodeError: not a Scenario proto.
    """
    kept = drop_fields(data, SCENARIO_FIELDS)
    if kept is None:  # not even valid framing: protobuf says why
        kept = data
    return scenario_pb2.Scenario.FromString(kept), kept


def scenario_from_proto(
    msg: scenario_pb2.Scenario, source: SourceRef | None = None, raw: bytes | None = None
) -> Scenario:
    """Canonical Scenario from a parsed `waymo.open_dataset.Scenario`.

    Args:
        msg: the parsed proto.
        source: where it was read from, kept on the result.
        raw: the bytes `msg` was parsed from, if at hand (saves serializing parts again for bulk decoding).

    Returns:
        The scenario; `sdc_index` is -1 when the proto has no sdc_track_index.

    Raises:
        RecordFormatError: the proto's parts disagree in shape (a track without one state per timestamp, ...).
    """
    if not isinstance(msg.scenario_id, str):  # a proto2 string field hands back bytes that are not UTF-8
        raise RecordFormatError(f"scenario_id {msg.scenario_id[:40]!r} is not UTF-8 text")
    num_steps = len(msg.timestamps_seconds)
    if num_steps == 0 and len(msg.tracks):
        num_steps = len(msg.tracks[0].states)
    if num_steps > LIMITS.steps:
        raise RecordFormatError(f"{num_steps} timestamps (steps), more than the limit of {LIMITS.steps}")
    for name in ("tracks_to_predict", "objects_of_interest"):
        if len(getattr(msg, name)) > LIMITS.tracks:
            raise RecordFormatError(f"{len(getattr(msg, name))} {name} entries, more than the limit of {LIMITS.tracks}")
    parts = field_bodies(raw, frozenset({_SCENARIO_TRACKS_FIELD, _SCENARIO_MAP_FIELD})) if raw is not None else None
    raw_tracks = parts[_SCENARIO_TRACKS_FIELD] if parts and len(parts[2]) == len(msg.tracks) else None
    raw_map = parts[_SCENARIO_MAP_FIELD] if parts and len(parts[8]) == len(msg.map_features) else None
    tracks = tracks_from_proto(msg.tracks, num_steps, raw_tracks)
    timestamps = np.array(msg.timestamps_seconds, dtype=np.float64)
    if timestamps.shape[0] != num_steps:
        timestamps = np.full(num_steps, np.nan)
    return Scenario(
        scenario_id=msg.scenario_id,
        timestamps=timestamps,
        current_time_index=int(msg.current_time_index),
        sdc_index=int(msg.sdc_track_index) if msg.HasField("sdc_track_index") else -1,
        tracks=tracks,
        tracks_to_predict=np.array([r.track_index for r in msg.tracks_to_predict], dtype=np.int64),
        difficulty=np.array([r.difficulty for r in msg.tracks_to_predict], dtype=np.int8),
        objects_of_interest=np.array(msg.objects_of_interest, dtype=np.int64),
        map=map_from_proto(msg.map_features, raw_map),
        traffic_lights=traffic_lights_from_proto(msg.dynamic_map_states, num_steps),
        source=source,
    )


def scenario_to_proto(s: Scenario) -> scenario_pb2.Scenario:
    """The `waymo.open_dataset.Scenario` proto of a canonical scenario (inverse of `scenario_from_proto`).

    Invalid states are written with zeros and valid=False; padded traffic-light slots are left out.
    """
    msg = scenario_pb2.Scenario(
        scenario_id=s.scenario_id, current_time_index=int(s.current_time_index)
    )
    msg.timestamps_seconds.extend(s.timestamps.tolist())
    if s.sdc_index >= 0:
        msg.sdc_track_index = int(s.sdc_index)
    tr = s.tracks
    cols = [tr.x, tr.y, tr.z, tr.length, tr.width, tr.height, tr.heading, tr.velocity_x, tr.velocity_y]
    for i in range(tr.num_objects):
        track = msg.tracks.add(id=int(tr.ids[i]), object_type=int(tr.object_types[i]))
        per_step = zip(*(c[i].tolist() for c in cols), tr.valid[i].tolist())
        for values in per_step:
            track.states.add(**dict(zip(_STATE_FIELDS, values)))
    msg.objects_of_interest.extend(s.objects_of_interest.tolist())
    for idx, diff in zip(s.tracks_to_predict.tolist(), s.difficulty.tolist()):
        msg.tracks_to_predict.add(track_index=idx, difficulty=diff)
    m = s.map
    for e in range(m.num_elements):
        kind = MapKind(int(m.kinds[e]))
        feature = msg.map_features.add(id=int(m.ids[e]))
        pts = [map_pb2.MapPoint(x=p[0], y=p[1], z=p[2]) for p in m.element(e).tolist()]
        if kind == MapKind.UNKNOWN:
            continue
        body = getattr(feature, _KIND_ONEOF[kind])
        body.SetInParent()
        if kind == MapKind.STOP_SIGN:
            if pts:
                body.position.CopyFrom(pts[0])
            continue
        if kind in (MapKind.LANE, MapKind.ROAD_LINE, MapKind.ROAD_EDGE):
            body.type = proto_type_of_roadgraph_type(kind, int(m.types[e]))
            body.polyline.extend(pts)
        else:
            body.polygon.extend(pts)
    lights = s.traffic_lights
    if lights.num_slots:
        for t in range(s.num_steps):
            step = msg.dynamic_map_states.add()
            for l in np.flatnonzero(lights.valid[t]).tolist():
                p = lights.stop_points[t, l].tolist()
                step.lane_states.add(
                    lane=int(lights.lane_ids[t, l]), state=int(lights.states[t, l]),
                    stop_point=map_pb2.MapPoint(x=p[0], y=p[1], z=p[2]),
                )
    return msg
