"""Deterministic synthetic Argoverse 2 motion-forecasting scenarios, written as the release lays them out.

A scene is a directory `<id>/` holding `scenario_<id>.parquet` (the release's 18 columns, one row per track and
observed step) and `log_map_archive_<id>.json` (lane segments with their boundaries and marks, drivable areas,
pedestrian crossings). The road network and agent motions are those of the WOMD-like generator (road_network.py,
agents.py) on Argoverse 2's timeline: 110 steps at 10 Hz, current index 49. Every AV2 object type appears: cars,
buses, a motorcyclist, cyclists, pedestrians, static objects; agents that appear only after the current step
(occluded), leave early or drop out for a while; the "AV" track drives the whole scene. The test split keeps the
50 observed steps only (num_timestamps 50), as AV2's test scenarios stop at step 49.
Scene i of a seed is the same whatever the number of scenes asked for.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import replace_durably
from ..schema.timeline import AV2
from ..schema.womd import ObjectType
from .agents import (
    AgentTrack,
    appear_late,
    crosswalk_x,
    lane_follower,
    leave_early,
    parked_vehicle,
    sidewalk_y,
    static_object,
    step_times,
    walker,
    with_gap,
)
from .generator import _WorldPose
from .road_network import CROSS_HALF, CROSS_X, HALF_LENGTH, LANE_WIDTH, RoadNetwork, build_road_network

SPLITS = ("training", "testing")
_TIMES = step_times(AV2)
_SEGMENT_M = 25.0  # AV2 lane segments are short pieces of lane
_MARKS = ("DASHED_WHITE", "SOLID_WHITE", "DOUBLE_SOLID_YELLOW", "DASHED_YELLOW", "DASH_SOLID_YELLOW",
          "DOUBLE_DASH_WHITE", "NONE", "UNKNOWN")


@dataclass(frozen=True)
class Av2Scene:
    """One synthetic AV2 scene: its id, its parquet columns (name -> numpy array) and its map document."""

    scenario_id: str
    columns: dict[str, np.ndarray]
    map_doc: dict


def _agents(rng: np.random.Generator, net: RoadNetwork) -> list[tuple[AgentTrack, str]]:
    """(track, AV2 object_type) of every agent, the AV first."""
    lanes, L, cur = net.lanes, HALF_LENGTH, AV2.current_step
    sdc_x = rng.uniform(-45.0, -5.0)
    av = lane_follower(rng, lanes["east_inner"], sdc_x + L, rng.uniform(3.0, 10.0), rng.uniform(-0.5, 0.5),
                       ObjectType.VEHICLE, times=_TIMES)
    av.valid[:] = True
    out = [(av, "vehicle")]
    car_lanes = [k for k, lane in lanes.items() if lane.role in ("car", "turn")]

    def car(kind: str = "vehicle") -> AgentTrack:
        lane = lanes[str(rng.choice(car_lanes))]
        s_sdc = float(np.argmin(np.linalg.norm(lane.points - np.array([sdc_x, 0.0]), axis=1))) * 0.5
        s_now = s_sdc + rng.uniform(-35.0, 55.0) if rng.random() < 0.8 else rng.uniform(0.0, lane.length)
        speed = 0.0 if rng.random() < 0.1 else rng.uniform(2.0, 7.0 if lane.role == "turn" else 14.0)
        return lane_follower(rng, lane, float(np.clip(s_now, 0.0, lane.length)), speed, rng.uniform(-1.0, 0.8),
                             ObjectType.VEHICLE, kind == "bus", times=_TIMES)

    for _ in range(int(rng.integers(8, 16))):
        kind = "bus" if rng.random() < 0.12 else "vehicle"
        out.append((car(kind), kind))
    for _ in range(int(rng.integers(2, 5))):  # seen only after the current step: occluded
        out.append((appear_late(car(), int(rng.integers(cur + 5, cur + 50))), "vehicle"))
    for _ in range(int(rng.integers(1, 3))):
        out.append((leave_early(car(), int(rng.integers(5, 90))), "vehicle"))
    for _ in range(int(rng.integers(1, 3))):  # a short occlusion, sometimes over the current step
        out.append((with_gap(car(), int(rng.integers(30, 100)), int(rng.integers(2, 15))), "vehicle"))
    out.append((car(), "motorcyclist"))
    for _ in range(int(rng.integers(2, 5))):
        side = int(rng.choice([-1, 1]))
        x = sdc_x + rng.uniform(-20.0, 50.0)
        out.append((parked_vehicle(rng, x, side * (CROSS_HALF + 1.1) - (1.0 if side > 0 else 0.0),
                                   0.0 if side < 0 else np.pi, times=_TIMES), "vehicle"))
    for _ in range(int(rng.integers(3, 8))):
        side = int(rng.choice([-1, 1]))
        start = np.array([sdc_x + rng.uniform(-25.0, 55.0), sidewalk_y(side) + rng.normal(0.0, 0.4)])
        speed = 0.0 if rng.random() < 0.25 else rng.uniform(0.8, 1.7)
        out.append((walker(rng, start, float(rng.choice([0.0, np.pi])), speed, ObjectType.PEDESTRIAN,
                           times=_TIMES), "pedestrian"))
    side = int(rng.choice([-1, 1]))
    start = np.array([crosswalk_x() + rng.normal(0.0, 0.5), side * CROSS_HALF - side * rng.uniform(0, 4)])
    out.append((walker(rng, start, -side * np.pi / 2, rng.uniform(1.0, 1.6), ObjectType.PEDESTRIAN, times=_TIMES),
                "pedestrian"))
    bike = lanes["bike_east"]
    for _ in range(int(rng.integers(1, 4))):
        out.append((lane_follower(rng, bike, sdc_x + L + rng.uniform(-30.0, 50.0), rng.uniform(2.5, 7.0),
                                  rng.uniform(-0.3, 0.3), ObjectType.CYCLIST, times=_TIMES), "cyclist"))
    for kind in ("static", "construction", "riderless_bicycle", "background", "unknown"):
        if rng.random() < 0.8:
            x, y = CROSS_X + rng.uniform(-25.0, 25.0), -CROSS_HALF - rng.uniform(1.0, 3.0)
            out.append((static_object(rng, x, y, times=_TIMES), kind))
    return out


def _categories(rng: np.random.Generator, agents: list[tuple[AgentTrack, str]]) -> tuple[np.ndarray, int]:
    """object_category per agent (0 fragment, 1 unscored, 2 scored, 3 focal) and the focal agent's index."""
    valid = np.stack([a.valid for a, _ in agents])
    cat = np.where(valid.sum(axis=1) < 20, 0, 1)
    full = np.flatnonzero(valid.all(axis=1) & np.array([k in ("vehicle", "bus") for _, k in agents]))
    full = full[full > 0]  # never the AV
    focal = int(rng.choice(full)) if full.size else 0
    scored = rng.choice(full, size=min(full.size, int(rng.integers(0, 4))), replace=False) if full.size else []
    cat[np.asarray(scored, np.int64)] = 2
    cat[focal] = 3
    cat[0] = 1
    return cat.astype(np.int64), focal


def _lane_segments(rng: np.random.Generator, net: RoadNetwork, pose: _WorldPose, first_id: int) -> dict:
    """AV2 lane segments of the network's lanes: pieces of about 25 m with their left and right boundaries."""
    segments: dict[str, dict] = {}
    ids = iter(range(first_id, first_id + 100_000))

    def pts(local: np.ndarray, z: bool = True) -> list[dict]:
        world = pose.xy(local)
        ground = pose.ground(local) if z else np.zeros(len(local))
        return [{"x": round(float(x), 2), "y": round(float(y), 2), "z": round(float(g), 2)}
                for (x, y), g in zip(world, ground)]

    for name, lane in net.lanes.items():
        half = (1.5 if lane.role == "bike" else LANE_WIDTH) / 2.0
        normal = np.stack([-lane.tangents[:, 1], lane.tangents[:, 0]], axis=-1)  # to the lane's left
        step = int(_SEGMENT_M / 0.5)
        starts = list(range(0, len(lane.points) - 1, step))
        seg_ids = [next(ids) for _ in starts]
        for j, (a, sid) in enumerate(zip(starts, seg_ids)):
            b = min(a + step, len(lane.points) - 1)
            centre = lane.points[a : b + 1]
            n = normal[a : b + 1]
            middle = centre[len(centre) // 2]
            in_junction = abs(middle[0] - CROSS_X) < CROSS_HALF and abs(middle[1]) < CROSS_HALF
            lane_type = "BIKE" if lane.role == "bike" else ("BUS" if name == "east_outer" and rng.random() < 0.3
                                                            else "VEHICLE")
            segments[str(sid)] = {
                "centerline": pts(centre, z=False),
                "id": sid,
                "is_intersection": bool(in_junction),
                "lane_type": lane_type,
                "left_lane_boundary": pts((centre + half * n)[:: 4 if len(centre) > 8 else 1]),
                "left_lane_mark_type": "NONE" if in_junction else str(rng.choice(_MARKS)),
                "left_neighbor_id": None,
                "predecessors": [seg_ids[j - 1]] if j else [],
                "right_lane_boundary": pts((centre - half * n)[:: 3 if len(centre) > 8 else 1]),
                "right_lane_mark_type": "NONE" if in_junction else str(rng.choice(_MARKS)),
                "right_neighbor_id": None,
                "successors": [seg_ids[j + 1]] if j + 1 < len(seg_ids) else [],
            }
    return segments


def _map_doc(rng: np.random.Generator, net: RoadNetwork, pose: _WorldPose) -> dict:
    L, w = HALF_LENGTH, LANE_WIDTH

    def ring(corners: np.ndarray) -> list[dict]:
        world, ground = pose.xy(corners), pose.ground(corners)
        return [{"x": round(float(x), 2), "y": round(float(y), 2), "z": round(float(g), 2)}
                for (x, y), g in zip(world, ground)]

    main = np.array([[-L, -CROSS_HALF], [L, -CROSS_HALF], [L, CROSS_HALF - 2.0], [-L, CROSS_HALF - 2.0]])
    cross = np.array([[CROSS_X - w - 1.0, -L], [CROSS_X + w + 1.0, -L], [CROSS_X + w + 1.0, L], [CROSS_X - w - 1.0, L]])
    x0 = CROSS_X - CROSS_HALF - 4.0
    edge1 = np.array([[x0, -CROSS_HALF], [x0, CROSS_HALF - 2.0]])
    edge2 = edge1 + np.array([4.0, 0.0])
    base = int(rng.integers(100_000_000, 300_000_000))
    return {
        "drivable_areas": {str(base + k): {"area_boundary": ring(c), "id": base + k}
                           for k, c in enumerate((main, cross))},
        "lane_segments": _lane_segments(rng, net, pose, base + 10),
        "pedestrian_crossings": {str(base + 5): {"edge1": ring(edge1), "edge2": ring(edge2), "id": base + 5}},
    }


def generate_av2_scene(seed: int, index: int) -> Av2Scene:
    """Scene `index` of the synthetic AV2 set with this seed (the full 110 steps)."""
    rng = np.random.default_rng([seed, index, 2])  # apart from the WOMD-like scenes of the same seed
    net = build_road_network(rng)
    pose = _WorldPose(rng)
    agents = _agents(rng, net)
    categories, focal = _categories(rng, agents)
    track_ids = ["AV"] + [str(i) for i in rng.choice(np.arange(10_000, 999_999), size=len(agents) - 1,
                                                      replace=False)]
    scenario_id = str(uuid.UUID(bytes=rng.bytes(16), version=4))
    start_ns = float(rng.integers(315_000_000, 316_000_000)) * 1e9
    steps = np.arange(AV2.num_steps)
    cols: dict[str, list] = {k: [] for k in ("observed", "track_id", "object_type", "object_category", "timestep",
                                             "position_x", "position_y", "heading", "velocity_x", "velocity_y")}
    for (a, kind), tid, cat in zip(agents, track_ids, categories):
        t = steps[a.valid]
        world = pose.xy(a.xy[a.valid])
        vel = a.velocity[a.valid] @ pose.rot.T
        cols["observed"].append(t <= AV2.current_step)
        cols["track_id"].append(np.full(len(t), tid, object))
        cols["object_type"].append(np.full(len(t), kind, object))
        cols["object_category"].append(np.full(len(t), cat, np.int64))
        cols["timestep"].append(t.astype(np.int64))
        cols["position_x"].append(world[:, 0])
        cols["position_y"].append(world[:, 1])
        cols["heading"].append(pose.heading(a.heading[a.valid]))
        cols["velocity_x"].append(vel[:, 0])
        cols["velocity_y"].append(vel[:, 1])
    columns = {k: np.concatenate(v) for k, v in cols.items()}
    n = len(columns["timestep"])
    columns.update({
        "scenario_id": np.full(n, scenario_id, object),
        "start_timestamp": np.full(n, start_ns),
        "end_timestamp": np.full(n, start_ns + (AV2.num_steps - 1) * 1e8),
        "num_timestamps": np.full(n, AV2.num_steps, np.int64),
        "focal_track_id": np.full(n, track_ids[focal], object),
        "city": np.full(n, "synthetic", object),
        "map_id": np.full(n, int(rng.integers(1, 100_000)), np.uint64),
        "slice_id": np.full(n, str(uuid.UUID(bytes=rng.bytes(16), version=4)), object),
    })
    return Av2Scene(scenario_id, columns, _map_doc(rng, net, pose))


def as_test_split(scene: Av2Scene) -> Av2Scene:
    """The scene as AV2's test split holds it: the observed steps 0..49 only, num_timestamps 50."""
    keep = scene.columns["timestep"] <= AV2.current_step
    cols = {k: v[keep] for k, v in scene.columns.items()}
    cols["num_timestamps"] = np.full(int(keep.sum()), AV2.history_only_steps, np.int64)
    cols["end_timestamp"] = cols["start_timestamp"] + AV2.current_step * 1e8
    return Av2Scene(scene.scenario_id, cols, scene.map_doc)


def parquet_table(scene: Av2Scene):
    """The scene's rows as a pyarrow table with the release's column types."""
    import pyarrow as pa

    types = {"observed": pa.bool_(), "track_id": pa.string(), "object_type": pa.string(),
             "object_category": pa.int64(), "timestep": pa.int64(), "position_x": pa.float64(),
             "position_y": pa.float64(), "heading": pa.float64(), "velocity_x": pa.float64(),
             "velocity_y": pa.float64(), "scenario_id": pa.string(), "start_timestamp": pa.float64(),
             "end_timestamp": pa.float64(), "num_timestamps": pa.int64(), "focal_track_id": pa.string(),
             "city": pa.string(), "map_id": pa.uint64(), "slice_id": pa.string()}
    return pa.table({k: pa.array(scene.columns[k], t) for k, t in types.items()})


def write_av2_scene(out_dir: str | os.PathLike, scene: Av2Scene, table=None) -> Path:
    """Write `out_dir/<id>/` (parquet and map json) atomically (a temporary directory renamed into place);
    `table`: the rows to write instead of the scene's (e.g. a damaged copy). Returns the scenario directory."""
    import pyarrow.parquet as pq

    out = Path(out_dir)
    final = out / scene.scenario_id
    tmp = out / f".{scene.scenario_id}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir(parents=True)
    try:
        pq.write_table(parquet_table(scene) if table is None else table,
                       tmp / f"scenario_{scene.scenario_id}.parquet")
        (tmp / f"log_map_archive_{scene.scenario_id}.json").write_text(json.dumps(scene.map_doc))
        if final.exists():
            shutil.rmtree(final)
        replace_durably(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return final


def write_av2_scenarios(out_dir: str | os.PathLike, scenes: Iterable[Av2Scene]) -> int:
    """Write each scene's directory under `out_dir`; returns their number."""
    n = 0
    for scene in scenes:
        write_av2_scene(out_dir, scene)
        n += 1
    return n
