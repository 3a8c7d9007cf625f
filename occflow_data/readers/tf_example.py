"""tf.Example (the challenge tutorial's format) <-> canonical Scenario (SPEC §1).

Slots: of the (normally 128) agent slots, a slot becomes a track if it has an id (state/id != -1) or is valid at
any step; empty padding slots are dropped, the rest keep their slot order. Past (10), current (1) and future (80)
steps are concatenated to 91. Values of invalid states (-1 in the record) become 0 with valid False. Roadgraph
samples (valid ones) are grouped into map elements by consecutive runs of the same id, kind from the type id.
Traffic lights come from the [steps x 16] arrays. Timestamps come from the agents' timestamp_micros (per step,
from any valid agent), else from the traffic lights' per-step timestamps, else are interpolated at 0.1 s.

Test split: a record whose 80 future steps are all invalid (no slot valid at any of them, as in WOMD's `testing`
tf.Examples, where every future field is -1 with valid 0) has no future to read: it becomes the history-only scene
of 11 steps (scenario/steps.py), exactly what the test split's Scenario protos give. Writing such a scene puts
back the 91-step layout with every future field -1 (valid 0, timestamps -1).
"""

from __future__ import annotations

import numpy as np

from ..errors import RecordFormatError
from ..scenario.scenario import MapElements, Scenario, SourceRef, TrafficLights, Tracks
from ..scenario.steps import HISTORY_ONLY_STEPS, history_only, is_history_only
from ..scenario.types import MapKind, kind_of_roadgraph_type
from .limits import LIMITS
from .protos import example_pb2

NUM_SLOTS = 128
NUM_TL_SLOTS = 16
MAX_ROADGRAPH_POINTS = 20000
PARTS = (("past", 10), ("current", 1), ("future", 80))
_STATE_FLOAT = ("x", "y", "z", "bbox_yaw", "length", "width", "height", "velocity_x", "velocity_y")
_STEP_DT = 0.1
MAX_FEATURE_VALUES = 3 * LIMITS.map_points  # the largest WOMD feature is roadgraph_samples/xyz (3 per sample)


_KIND_OF = {"i": "int64_list", "u": "int64_list", "f": "float_list"}


class _Features:
    """Typed access to an Example's feature map with errors that name the key.

    A feature must hold the list kind its values have in WOMD (int64_list for ids, types, flags and times,
    float_list for coordinates and sizes): a float list where an int list belongs (NaN valid flags) is refused,
    not cast. Sizes are checked before any value is copied.
    """

    def __init__(self, example: example_pb2.Example):
        self._map = example.features.feature

    def __contains__(self, key: str) -> bool:
        return key in self._map

    def get(self, key: str, dtype, required: bool = True, shape: tuple[int, ...] | None = None) -> np.ndarray | None:
        """The values of `key` as `dtype`, reshaped to `shape` if given (checked before the values are copied)."""
        f = self._map.get(key)
        if f is None:
            if required:
                raise RecordFormatError(f"tf.Example lacks feature '{key}'")
            return None
        kind = f.WhichOneof("kind")
        if kind is None:
            values = ()
        else:
            want = _KIND_OF[np.dtype(dtype).kind]
            if kind != want:
                raise RecordFormatError(f"tf.Example feature '{key}' is a {kind}, expected a {want}")
            values = getattr(f, kind).value
        if shape is not None and len(values) != int(np.prod(shape)):
            raise RecordFormatError(f"tf.Example feature '{key}' has {len(values)} values, expected "
                                    + " x ".join(map(str, shape)))
        if len(values) > MAX_FEATURE_VALUES:
            raise RecordFormatError(f"tf.Example feature '{key}' has {len(values)} values, more than the limit of "
                                    f"{MAX_FEATURE_VALUES}")
        v = np.array(values, dtype=dtype)
        return v if shape is None else v.reshape(shape)

    def length(self, key: str) -> int:
        """How many values `key` holds (0 if absent), without copying them."""
        f = self._map.get(key)
        kind = None if f is None else f.WhichOneof("kind")
        return 0 if kind is None else len(getattr(f, kind).value)

    def bytes(self, key: str) -> bytes:
        f = self._map.get(key)
        if f is None or f.WhichOneof("kind") != "bytes_list" or len(f.bytes_list.value) != 1:
            raise RecordFormatError(f"tf.Example feature '{key}' must be one bytes value")
        return f.bytes_list.value[0]


def _per_step(feats: _Features, prefix: str, name: str, rows: int, dtype, required: bool = True) -> np.ndarray | None:
    """[rows, 91] from the past/current/future features `{prefix}/{part}/{name}` (row-major [rows, steps])."""
    parts = []
    for part, steps in PARTS:
        v = feats.get(f"{prefix}/{part}/{name}", dtype, required, shape=(rows, steps))
        if v is None:
            return None
        parts.append(v)
    return np.concatenate(parts, axis=1)


def _steps_major(feats: _Features, prefix: str, name: str, slots: int, dtype, required: bool = True):
    """[91, slots] from the past/current/future features `{prefix}/{part}/{name}` (row-major [steps, slots])."""
    parts = []
    for part, steps in PARTS:
        v = feats.get(f"{prefix}/{part}/{name}", dtype, required, shape=(steps, slots))
        if v is None:
            return None
        parts.append(v)
    return np.concatenate(parts, axis=0)


def _timestamps(feats: _Features, agent_micros: np.ndarray, valid: np.ndarray) -> np.ndarray:
    num_steps = valid.shape[1]
    micros = np.where(valid, agent_micros, -1).max(axis=0, initial=-1).astype(np.float64)
    known = micros >= 0
    tl = _steps_major(feats, "traffic_light_state", "timestamp_micros", 1, np.int64, required=False)
    if tl is not None:
        tl = tl[:, 0]
        fill = ~known & (tl >= 0)
        micros[fill], known = tl[fill], known | fill
    seconds = micros / 1e6
    if not known.any():
        return np.arange(num_steps, dtype=np.float64) * _STEP_DT
    if not known.all():
        steps = np.arange(num_steps, dtype=np.float64)
        k = np.flatnonzero(known)
        seconds = np.interp(steps, k, seconds[k])
        seconds[: k[0]] = seconds[k[0]] - (k[0] - steps[: k[0]]) * _STEP_DT
        seconds[k[-1] + 1 :] = seconds[k[-1]] + (steps[k[-1] + 1 :] - k[-1]) * _STEP_DT
    return seconds


_KIND_OF_TYPE = np.array([int(kind_of_roadgraph_type(t)) for t in range(21)], np.int8)  # roadgraph type -> MapKind


def _map(feats: _Features) -> MapElements:
    n = feats.length("roadgraph_samples/id")
    if n > LIMITS.map_points:
        raise RecordFormatError(f"{n} roadgraph samples, more than the limit of {LIMITS.map_points}")
    ids = feats.get("roadgraph_samples/id", np.int64, required=False)
    if ids is None or ids.size == 0:
        return MapElements.empty()
    sizes = {k: feats.length(f"roadgraph_samples/{k}") for k in ("type", "valid", "xyz")}
    if sizes["type"] != n or sizes["valid"] != n or sizes["xyz"] != 3 * n:
        raise RecordFormatError(
            f"roadgraph_samples sizes disagree: id {n}, type {sizes['type']}, valid {sizes['valid']}, "
            f"xyz {sizes['xyz']} (3 x id)"
        )
    types = feats.get("roadgraph_samples/type", np.int64)
    valid = feats.get("roadgraph_samples/valid", np.int64)
    xyz = feats.get("roadgraph_samples/xyz", np.float32, shape=(n, 3))
    keep = np.flatnonzero(valid > 0)
    if keep.size == 0:  # every sample invalid: a scene without a map
        return MapElements.empty()
    ids, types, xyz = ids[keep], types[keep], xyz[keep]
    starts = np.flatnonzero(np.r_[True, (ids[1:] != ids[:-1]) | (np.diff(keep) != 1)])
    elem_types = types[starts]
    known = (elem_types >= 0) & (elem_types < len(_KIND_OF_TYPE))
    return MapElements(
        ids=ids[starts],
        kinds=np.where(known, _KIND_OF_TYPE[np.where(known, elem_types, 0)], int(MapKind.UNKNOWN)).astype(np.int8),
        types=np.where((elem_types >= 1) & (elem_types <= 20), elem_types, 0).astype(np.int16),
        offsets=np.r_[starts, keep.size].astype(np.int64),
        points=xyz.astype(np.float64),
    )


def _traffic_lights(feats: _Features) -> TrafficLights | None:
    if "traffic_light_state/current/state" not in feats:
        return None
    slots = feats.length("traffic_light_state/current/state")
    if slots > LIMITS.light_slots:
        raise RecordFormatError(f"{slots} traffic-light slots, more than the limit of {LIMITS.light_slots}")
    get = lambda name, dtype: _steps_major(feats, "traffic_light_state", name, slots, dtype)  # noqa: E731
    state, valid, lane = get("state", np.int64), get("valid", np.int64) > 0, get("id", np.int64)
    xyz = np.stack([get(c, np.float32) for c in ("x", "y", "z")], axis=-1).astype(np.float64)
    return TrafficLights(
        lane_ids=np.where(valid, lane, 0),
        states=np.where(valid, state, 0).astype(np.int8),
        stop_points=np.where(valid[..., None], xyz, 0.0),
        valid=valid,
    )


def scenario_from_example(example: example_pb2.Example, source: SourceRef | None = None) -> Scenario:
    """Canonical Scenario from a parsed `tensorflow.Example` of the WOMD motion tf.Example format.

    Args:
        example: the parsed proto.
        source: where it was read from, kept on the result.

    Returns:
        The scenario (tracks as the module docstring says; `sdc_index` -1 if no kept slot has is_sdc); 11 steps
        (history only) when no slot is valid at any future step.

    Raises:
        RecordFormatError: a required feature is missing or has the wrong number of values.
    """
    feats = _Features(example)
    raw_id = feats.bytes("scenario/id")
    try:
        scenario_id = raw_id.decode("utf-8")
    except UnicodeDecodeError:
        raise RecordFormatError(f"tf.Example feature 'scenario/id' {raw_id[:40]!r} is not UTF-8 text") from None
    n = feats.length("state/id")
    if n > LIMITS.tracks:
        raise RecordFormatError(f"tf.Example has {n} agent slots, more than the limit of {LIMITS.tracks}")
    slot_ids = feats.get("state/id", np.float32)
    if not np.isfinite(slot_ids).all():
        raise RecordFormatError("tf.Example feature 'state/id' holds non-finite values")
    valid = _per_step(feats, "state", "valid", n, np.int64) > 0
    keep = np.flatnonzero((slot_ids != -1) | valid.any(axis=1))
    valid = valid[keep]
    values = {name: _per_step(feats, "state", name, n, np.float32)[keep] for name in _STATE_FLOAT}
    for v in values.values():
        v[~valid] = 0.0

    def slot_flags(key: str) -> np.ndarray:
        v = feats.get(key, np.int64, required=False, shape=(n,))
        return np.zeros(keep.size, np.int64) if v is None else v[keep]

    types = feats.get("state/type", np.float32, shape=(n,))[keep]
    tracks = Tracks(
        ids=slot_ids[keep].astype(np.int64),
        object_types=np.where((types >= 0) & (types <= 4), types, 0).astype(np.int8),
        x=values["x"].astype(np.float64),
        y=values["y"].astype(np.float64),
        z=values["z"].astype(np.float64),
        length=values["length"],
        width=values["width"],
        height=values["height"],
        heading=values["bbox_yaw"],
        velocity_x=values["velocity_x"],
        velocity_y=values["velocity_y"],
        valid=valid,
    )
    is_sdc = np.flatnonzero(slot_flags("state/is_sdc") > 0)
    predict = np.flatnonzero(slot_flags("state/tracks_to_predict") > 0)
    micros = _per_step(feats, "state", "timestamp_micros", n, np.int64, required=False)
    timestamps = (
        _timestamps(feats, micros[keep], valid)
        if micros is not None
        else np.arange(valid.shape[1], dtype=np.float64) * _STEP_DT
    )
    lights = _traffic_lights(feats)
    scenario = Scenario(
        scenario_id=scenario_id,
        timestamps=timestamps,
        current_time_index=PARTS[0][1],
        sdc_index=int(is_sdc[0]) if is_sdc.size else -1,
        tracks=tracks,
        tracks_to_predict=predict.astype(np.int64),
        difficulty=slot_flags("state/difficulty_level")[predict].astype(np.int8),
        objects_of_interest=tracks.ids[slot_flags("state/objects_of_interest") > 0],
        map=_map(feats),
        traffic_lights=lights if lights is not None else TrafficLights.empty(valid.shape[1]),
        source=source,
    )
    return scenario if valid[:, HISTORY_ONLY_STEPS:].any() else history_only(scenario)


def _put(example: example_pb2.Example, key: str, values: np.ndarray) -> None:
    f = example.features.feature[key]
    if values.dtype.kind == "f":
        f.float_list.value.extend(values.astype(np.float32).ravel().tolist())
    else:
        f.int64_list.value.extend(values.astype(np.int64).ravel().tolist())


def scenario_to_example(s: Scenario) -> example_pb2.Example:
    """The WOMD motion tf.Example of a canonical scenario (inverse of `scenario_from_example` up to float32).

    Tracks fill slots 0..A-1 (A <= 128), empty slots hold -1; invalid states hold -1; speed and vel_yaw are
    derived from the velocity. Map elements are written point by point (at most 20,000 points, the rest
    dropped), direction = unit vector to the next point of the element. Traffic lights fill slots 0..L-1 (L <= 16).
    A history-only scene (11 steps, the test split) is written in the 91-step layout with an all-invalid future.

    Raises:
        ValueError: more than 128 tracks or 16 traffic-light slots, or not 91 (or 11) steps with current index 10.
    """
    test_split = is_history_only(s)
    if test_split:
        s = _with_invalid_future(s)
    tr, t_total = s.tracks, s.num_steps
    if tr.num_objects > NUM_SLOTS:
        raise ValueError(f"{tr.num_objects} tracks do not fit the {NUM_SLOTS} tf.Example slots")
    if t_total != sum(steps for _, steps in PARTS) or s.current_time_index != PARTS[0][1]:
        raise ValueError(f"tf.Example needs 91 (or 11) steps with current index 10, got {t_total} and "
                         f"{s.current_time_index}")
    if s.traffic_lights.num_slots > NUM_TL_SLOTS:
        raise ValueError(f"{s.traffic_lights.num_slots} traffic-light slots do not fit the {NUM_TL_SLOTS} of tf.Example")
    ex = example_pb2.Example()
    ex.features.feature["scenario/id"].bytes_list.value.append(s.scenario_id.encode())
    a = tr.num_objects

    def slots(values: np.ndarray, fill) -> np.ndarray:
        out = np.full((NUM_SLOTS,) + values.shape[1:], fill, dtype=values.dtype)
        out[:a] = values
        return out

    valid = slots(tr.valid, False)
    _put(ex, "state/id", slots(tr.ids.astype(np.float32), -1.0))
    _put(ex, "state/type", slots(tr.object_types.astype(np.float32), -1.0))
    flags = np.zeros((4, a), np.int64)
    if s.sdc_index >= 0:
        flags[0, s.sdc_index] = 1
    flags[1, s.tracks_to_predict] = 1
    flags[2] = np.isin(tr.ids, s.objects_of_interest)
    flags[3, s.tracks_to_predict] = s.difficulty
    for key, row in zip(("is_sdc", "tracks_to_predict", "objects_of_interest", "difficulty_level"), flags):
        _put(ex, f"state/{key}", slots(row, 0))
    speed = np.hypot(tr.velocity_x, tr.velocity_y)
    vel_yaw = np.arctan2(tr.velocity_y, tr.velocity_x)
    columns = {
        "x": tr.x, "y": tr.y, "z": tr.z, "bbox_yaw": tr.heading, "length": tr.length, "width": tr.width,
        "height": tr.height, "velocity_x": tr.velocity_x, "velocity_y": tr.velocity_y, "vel_yaw": vel_yaw,
        "speed": speed,
    }
    micros = np.round(s.timestamps * 1e6).astype(np.int64)
    if test_split:
        micros[HISTORY_ONLY_STEPS:] = -1
    start = 0
    for part, steps in PARTS:
        sl = slice(start, start + steps)
        for name, col in columns.items():
            v = slots(col[:, sl].astype(np.float32), -1.0)
            v[~valid[:, sl]] = -1.0
            _put(ex, f"state/{part}/{name}", v)
        _put(ex, f"state/{part}/valid", valid[:, sl].astype(np.int64))
        _put(ex, f"state/{part}/timestamp_micros", np.where(valid[:, sl], micros[None, sl], -1))
        start += steps
    _put_map(ex, s.map)
    _put_traffic_lights(ex, s.traffic_lights, micros)
    return ex


def _with_invalid_future(s: Scenario) -> Scenario:
    """A history-only scene padded to 91 steps: future states invalid (zeros), no traffic lights there."""
    total = sum(steps for _, steps in PARTS)
    pad = total - s.num_steps

    def padded(a: np.ndarray, axis: int) -> np.ndarray:
        widths = [(0, 0)] * a.ndim
        widths[axis] = (0, pad)
        return np.pad(a, widths)

    tr, tl = s.tracks, s.traffic_lights
    tracks = Tracks(**{name: padded(getattr(tr, name), 1) if getattr(tr, name).ndim == 2 else getattr(tr, name)
                       for name in Tracks.__dataclass_fields__})
    lights = TrafficLights(**{name: padded(getattr(tl, name), 0) for name in TrafficLights.__dataclass_fields__})
    timestamps = np.r_[s.timestamps, s.timestamps[-1] + _STEP_DT * np.arange(1, pad + 1)]
    return Scenario(**{**{name: getattr(s, name) for name in Scenario.__dataclass_fields__},
                       "timestamps": timestamps, "tracks": tracks, "traffic_lights": lights})


def _put_map(ex: example_pb2.Example, m: MapElements) -> None:
    n = min(m.num_points, MAX_ROADGRAPH_POINTS)
    elem = m.point_element[:n]
    xyz = np.full((MAX_ROADGRAPH_POINTS, 3), -1.0, np.float32)
    direction = np.zeros((MAX_ROADGRAPH_POINTS, 3), np.float32)
    ids = np.full(MAX_ROADGRAPH_POINTS, -1, np.int64)
    types = np.full(MAX_ROADGRAPH_POINTS, -1, np.int64)
    valid = np.zeros(MAX_ROADGRAPH_POINTS, np.int64)
    pts = m.points[:n]
    xyz[:n], ids[:n], types[:n], valid[:n] = pts, m.ids[elem], m.types[elem], 1
    if n > 1:
        step = pts[1:] - pts[:-1]
        same = elem[1:] == elem[:-1]
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        direction[: n - 1] = np.where(same[:, None] & (norm > 0), step / np.maximum(norm, 1e-12), 0.0)
    _put(ex, "roadgraph_samples/xyz", xyz)
    _put(ex, "roadgraph_samples/dir", direction)
    _put(ex, "roadgraph_samples/id", ids)
    _put(ex, "roadgraph_samples/type", types)
    _put(ex, "roadgraph_samples/valid", valid)


def _put_traffic_lights(ex: example_pb2.Example, lights: TrafficLights, micros: np.ndarray) -> None:
    t_total, l = lights.valid.shape
    valid = np.zeros((t_total, NUM_TL_SLOTS), bool)
    valid[:, :l] = lights.valid
    state = np.full((t_total, NUM_TL_SLOTS), -1, np.int64)
    lane = np.full((t_total, NUM_TL_SLOTS), -1, np.int64)
    xyz = np.full((t_total, NUM_TL_SLOTS, 3), -1.0, np.float32)
    state[:, :l] = np.where(lights.valid, lights.states, -1)
    lane[:, :l] = np.where(lights.valid, lights.lane_ids, -1)
    xyz[:, :l] = np.where(lights.valid[..., None], lights.stop_points, -1.0)
    start = 0
    for part, steps in PARTS:
        sl = slice(start, start + steps)
        _put(ex, f"traffic_light_state/{part}/state", state[sl])
        _put(ex, f"traffic_light_state/{part}/valid", valid[sl].astype(np.int64))
        _put(ex, f"traffic_light_state/{part}/id", lane[sl])
        for c, name in enumerate("xyz"):
            _put(ex, f"traffic_light_state/{part}/{name}", xyz[sl, :, c])
        _put(ex, f"traffic_light_state/{part}/timestamp_micros", micros[sl])
        start += steps
