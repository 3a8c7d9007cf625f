"""tf.Example -> canonical scenario on hand-built records: which slots become tracks, -1 handling, roadgraph runs,
traffic lights, timestamps, and errors naming the feature."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.errors import RecordFormatError
from occflow_data.readers.protos import example_pb2
from occflow_data.readers.tf_example import PARTS, scenario_from_example
from occflow_data.scenario import MapKind

N = 4  # agent slots
STEPS = 91
TL = 2  # traffic-light slots
SLOT_KEYS = ("id", "type", "is_sdc", "tracks_to_predict", "difficulty_level", "objects_of_interest")


def _arrays() -> dict[str, np.ndarray]:
    """Slot 0: id 5, vehicle, valid throughout. Slot 1: no id (-1) but valid at step 50 only.
    Slot 2: padding (no id, never valid). Slot 3: id 8, pedestrian, never valid."""
    valid = np.zeros((N, STEPS), np.int64)
    valid[0] = 1
    valid[1, 50] = 1
    x = np.where(valid > 0, np.arange(STEPS, dtype=np.float32)[None] + 100 * np.arange(N)[:, None], -1.0)
    micros = np.where(valid > 0, np.arange(STEPS)[None] * 100_000 + 7, -1)
    arr = {
        "state/id": np.array([5, -1, -1, 8], np.float32),
        "state/type": np.array([1, 3, -1, 2], np.float32),
        "state/is_sdc": np.array([1, 0, 0, 0]),
        "state/tracks_to_predict": np.array([1, 1, 0, 0]),
        "state/difficulty_level": np.array([2, 1, 0, 0]),
        "state/objects_of_interest": np.array([0, 0, 0, 1]),
        "state/valid": valid,
        "state/x": x.astype(np.float32),
        "state/timestamp_micros": micros,
    }
    for name in ("y", "z", "bbox_yaw", "length", "width", "height", "velocity_x", "velocity_y"):
        arr[f"state/{name}"] = np.where(valid > 0, 0.5, -1.0).astype(np.float32)
    arr["roadgraph_samples/id"] = np.array([1, 1, 1, 2, 2, 1, 1, 3])
    arr["roadgraph_samples/type"] = np.array([2, 2, 2, 18, 18, 15, 15, 1])
    arr["roadgraph_samples/valid"] = np.array([1, 1, 1, 1, 1, 1, 1, 0])
    arr["roadgraph_samples/xyz"] = np.arange(24, dtype=np.float32).reshape(8, 3)
    tl_valid = np.zeros((STEPS, TL), np.int64)
    tl_valid[:, 0] = 1
    tl_valid[30:, 1] = 1
    arr["traffic_light_state/state"] = np.where(tl_valid > 0, np.array([[4, 6]]), -1)
    arr["traffic_light_state/valid"] = tl_valid
    arr["traffic_light_state/id"] = np.where(tl_valid > 0, np.array([[21, 22]]), -1)
    for c in "xyz":
        arr[f"traffic_light_state/{c}"] = np.where(tl_valid > 0, 3.0, -1.0).astype(np.float32)
    arr["traffic_light_state/timestamp_micros"] = np.arange(STEPS)[:, None] * 100_000
    return arr


def _example(arr: dict[str, np.ndarray], drop: tuple[str, ...] = ()) -> example_pb2.Example:
    ex = example_pb2.Example()
    ex.features.feature["scenario/id"].bytes_list.value.append(b"ex1")
    for key, v in arr.items():
        if key.startswith("roadgraph") or key in [f"state/{k}" for k in SLOT_KEYS]:
            parts = [(key, v)]
        else:
            prefix, name = key.split("/", 1)
            start, parts = 0, []
            axis = 0 if prefix == "traffic_light_state" else 1
            for part, steps in PARTS:
                sl = [slice(None)] * v.ndim
                sl[axis] = slice(start, start + steps)
                parts.append((f"{prefix}/{part}/{name}", v[tuple(sl)]))
                start += steps
        for k, p in parts:
            if k in drop:
                continue
            f = ex.features.feature[k]
            (f.float_list if p.dtype.kind == "f" else f.int64_list).value.extend(p.ravel().tolist())
    return ex


def test_slots_with_an_id_or_any_valid_step_become_tracks():
    s = scenario_from_example(_example(_arrays()))
    s.validate()
    tr = s.tracks
    assert s.scenario_id == "ex1" and s.current_time_index == 10
    assert tr.ids.tolist() == [5, -1, 8]  # slot 2 (no id, never valid) is padding
    assert tr.object_types.tolist() == [1, 3, 2]
    assert tr.valid.sum(axis=1).tolist() == [91, 1, 0] and tr.valid[1, 50]
    assert s.sdc_index == 0
    assert s.tracks_to_predict.tolist() == [0, 1] and s.difficulty.tolist() == [2, 1]
    assert s.objects_of_interest.tolist() == [8]
    # Past, current and future are concatenated; -1 of invalid states becomes 0.
    assert tr.x[0].tolist() == list(range(91)) and tr.x.dtype == np.float64
    assert tr.x[1, 50] == 150.0 and np.count_nonzero(tr.x[1]) == 1
    assert np.all(tr.length[2] == 0) and tr.length[0, 0] == np.float32(0.5)


def test_roadgraph_grouped_by_runs_of_one_id():
    m = scenario_from_example(_example(_arrays())).map
    assert m.ids.tolist() == [1, 2, 1]  # id 1 appears in two runs: two elements
    assert m.types.tolist() == [2, 18, 15]
    assert m.kinds.tolist() == [MapKind.LANE, MapKind.CROSSWALK, MapKind.ROAD_EDGE]
    assert m.offsets.tolist() == [0, 3, 5, 7]  # the invalid sample is dropped
    assert m.element(1).tolist() == [[9.0, 10.0, 11.0], [12.0, 13.0, 14.0]]


def test_traffic_lights_per_step():
    tl = scenario_from_example(_example(_arrays())).traffic_lights
    assert tl.valid.shape == (91, 2)
    assert tl.valid[:, 0].all() and not tl.valid[:30, 1].any() and tl.valid[30:, 1].all()
    assert tl.states[29].tolist() == [4, 0] and tl.states[30].tolist() == [4, 6]
    assert tl.lane_ids[90].tolist() == [21, 22] and tl.stop_points[90, 1].tolist() == [3.0, 3.0, 3.0]


def test_timestamps_from_agents_then_lights_then_interpolated():
    arr = _arrays()
    s = scenario_from_example(_example(arr))
    assert s.timestamps[[0, 10, 90]].tolist() == [7e-6, 1.000007, 9.000007]  # from the valid agent
    arr["state/valid"][0, 60:] = 0
    s = scenario_from_example(_example(arr))
    assert s.timestamps[60] == 6.0 and s.timestamps[59] == 5.900007  # from the lights where no agent is valid
    drop = tuple(f"traffic_light_state/{p}/timestamp_micros" for p, _ in PARTS)
    s = scenario_from_example(_example(arr, drop=drop))
    np.testing.assert_allclose(s.timestamps[60:], 5.900007 + 0.1 * np.arange(1, 32))


def test_missing_and_misshaped_features_are_named():
    with pytest.raises(RecordFormatError, match="lacks feature 'state/future/bbox_yaw'"):
        scenario_from_example(_example(_arrays(), drop=("state/future/bbox_yaw",)))
    arr = _arrays()
    arr["state/id"] = np.array([5, -1, -1], np.float32)
    with pytest.raises(RecordFormatError, match=r"'state/past/valid' has 40 values, expected 3 x 10"):
        scenario_from_example(_example(arr))
    ex = _example(_arrays())
    del ex.features.feature["scenario/id"]
    with pytest.raises(RecordFormatError, match="'scenario/id' must be one bytes value"):
        scenario_from_example(ex)
