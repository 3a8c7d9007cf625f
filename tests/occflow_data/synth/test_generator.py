"""The synthetic generator: deterministic, valid, and covering every case the real data has."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from occflow_data.scenario import MapKind, ObjectType, RoadgraphType, TrafficLightState
from occflow_data.scenario.validate import scenario_problems
from occflow_data.synth import generate_scenario, generate_scenarios


@pytest.fixture(scope="module")
def scenes():
    return generate_scenarios(4, seed=0)


def _arrays(s) -> dict[str, np.ndarray]:
    out = {}
    for part in ("tracks", "map", "traffic_lights"):
        obj = getattr(s, part)
        out.update({f"{part}.{f.name}": getattr(obj, f.name) for f in dataclasses.fields(obj)})
    return out


def test_deterministic_and_independent_of_count(scenes):
    again = generate_scenarios(2, seed=0)
    alone = generate_scenario(0, 3)
    for a, b in [(scenes[0], again[0]), (scenes[1], again[1]), (scenes[3], alone)]:
        assert a.scenario_id == b.scenario_id and a.sdc_index == b.sdc_index
        for k, v in _arrays(a).items():
            np.testing.assert_array_equal(v, _arrays(b)[k], err_msg=k)
    other = generate_scenario(1, 0)
    assert other.scenario_id != scenes[0].scenario_id
    assert len({s.scenario_id for s in scenes}) == 4
    with pytest.raises(ValueError, match="must be >= 0"):
        generate_scenarios(-1, seed=0)


def test_scenes_are_valid_womd_shapes(scenes):
    for s in scenes:
        assert scenario_problems(s) == []
        assert s.num_steps == 91 and s.current_time_index == 10
        np.testing.assert_array_equal(s.timestamps, np.arange(91) / 10.0)
        assert s.tracks.valid[s.sdc_index].all()
        assert s.tracks.object_types[s.sdc_index] == ObjectType.VEHICLE
        assert 20 <= s.tracks.num_objects <= 128 and len(np.unique(s.tracks.ids)) == s.tracks.num_objects
        # WOMD-sized world coordinates: the SDC frame transform matters.
        assert np.abs(s.sdc_pose()[:2]).max() > 100.0
        # Tracks to predict: fully valid, not the SDC, in row order.
        assert 1 <= s.tracks_to_predict.size <= 8 and np.all(np.diff(s.tracks_to_predict) > 0)
        assert s.tracks.valid[s.tracks_to_predict].all() and s.sdc_index not in s.tracks_to_predict
        assert set(s.difficulty.tolist()) <= {1, 2}
        # Invalid states hold zeros, as the readers give them.
        assert np.all(s.tracks.x[~s.tracks.valid] == 0) and np.all(s.tracks.length[~s.tracks.valid] == 0)


def test_agents_cover_types_and_validity_patterns(scenes):
    for s in scenes:
        tr, v = s.tracks, s.tracks.valid
        counts = np.bincount(tr.object_types, minlength=5)
        assert counts[ObjectType.VEHICLE] >= 12 and counts[ObjectType.PEDESTRIAN] >= 3
        assert counts[ObjectType.CYCLIST] >= 1
        occluded = v.any(axis=1) & ~v[:, :11].any(axis=1)  # valid only in the future
        assert occluded.sum() >= 3
        assert np.any(occluded & tr.of_type(ObjectType.PEDESTRIAN))
        first, last = v.argmax(axis=1), 90 - v[:, ::-1].argmax(axis=1)
        gaps = v.any(axis=1) & (v.sum(axis=1) < last - first + 1)
        assert gaps.sum() >= 1
        assert np.sum(v[:, :11].any(axis=1) & (last < 90)) >= 1  # leaves before the end
        speed = np.hypot(tr.velocity_x, tr.velocity_y)
        assert np.sum((speed[:, 10] == 0) & v[:, 10] & tr.of_type(ObjectType.VEHICLE)) >= 3  # parked
        near = v[:, 10] & (np.hypot(tr.x[:, 10] - tr.x[s.sdc_index, 10], tr.y[:, 10] - tr.y[s.sdc_index, 10]) < 40)
        assert near.sum() >= 8  # plenty inside the 80 m output grid
    assert any(np.any(s.tracks.object_types == ObjectType.OTHER) for s in scenes)


def test_motion_is_consistent(scenes):
    for s in scenes:
        tr, v = s.tracks, s.tracks.valid
        run = v[:, :-2] & v[:, 1:-1] & v[:, 2:]
        moved = np.stack([tr.x[:, 2:] - tr.x[:, :-2], tr.y[:, 2:] - tr.y[:, :-2]], axis=-1) / 0.2
        vel = np.stack([tr.velocity_x[:, 1:-1], tr.velocity_y[:, 1:-1]], axis=-1)
        err = np.linalg.norm(moved - vel, axis=-1)
        moving = run & (np.linalg.norm(vel, axis=-1) > 0.5)
        assert moving.sum() > 500 and err[moving].max() < 0.05  # velocity = displacement per second
        assert np.percentile(err[run], 99) < 0.3  # parked cars jitter by centimetres
        fast = v & (np.hypot(tr.velocity_x, tr.velocity_y) > 1.0) & tr.of_type(ObjectType.VEHICLE)[:, None]
        dh = np.angle(np.exp(1j * (tr.heading - np.arctan2(tr.velocity_y, tr.velocity_x))))
        assert np.abs(dh[fast]).max() < 0.1  # heading = lane tangent = direction of motion
        assert np.all(tr.length[v] > 0.3) and np.all(tr.height[v] > 0.5)


def test_map_has_every_kind_and_womd_spacing(scenes):
    for s in scenes:
        m = s.map
        assert set(m.kinds.tolist()) == set(range(1, 8))
        types = set(m.types.tolist())
        assert {0, 3, 6, 7, 15, 16, 17, 18, 19, 20} <= types and types & {1, 2}
        assert types <= {int(t) for t in RoadgraphType}
        lanes = np.flatnonzero(m.is_kind(MapKind.LANE))
        step = np.concatenate([np.linalg.norm(np.diff(m.element(e), axis=0), axis=1) for e in lanes])
        assert np.abs(step - 0.5).max() < 0.01
        stops = np.flatnonzero(m.is_kind(MapKind.STOP_SIGN))
        assert all(np.diff(m.offsets)[e] == 1 for e in stops)
        polygons = np.flatnonzero(m.is_kind(MapKind.CROSSWALK, MapKind.SPEED_BUMP, MapKind.DRIVEWAY))
        assert all(np.diff(m.offsets)[e] >= 4 for e in polygons)
        assert len(np.unique(m.ids)) == m.num_elements


def test_traffic_lights_change_and_sit_on_lanes(scenes):
    seen = set()
    for s in scenes:
        tl = s.traffic_lights
        assert 4 <= tl.num_slots <= 16
        per_step = tl.valid.sum(axis=1)
        assert per_step.min() < per_step.max()  # a light drops out for a while
        lane_ids = set(s.map.ids[s.map.is_kind(MapKind.LANE)].tolist())
        assert set(tl.lane_ids[tl.valid].tolist()) <= lane_ids
        states = tl.states[tl.valid]
        seen |= set(states.tolist())
        # The state of one lane changes during the scene.
        lane = tl.lane_ids[10, 0]
        track = [int(tl.states[t][tl.valid[t] & (tl.lane_ids[t] == lane)][0]) for t in range(91)]
        assert len(set(track)) >= 2
    assert seen == {int(x) for x in TrafficLightState}
