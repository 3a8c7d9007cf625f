"""Deterministic WOMD-like synthetic scenarios, built directly in the canonical form.

Each scene: the road network of road_network.py rotated and shifted to a random world pose (WOMD-sized
coordinates), an SDC on an eastbound lane valid throughout, 20-60 other agents of every type and validity
pattern, traffic lights changing state on the main road, the crossing road and the turn lanes, 91 steps at
0.1 s with current index 10. Scene i of seed s is the same whatever the number of scenes asked for.
"""

from __future__ import annotations

import numpy as np

from ..scenario.scenario import MapElements, Scenario, TrafficLights, Tracks
from ..scenario.types import ObjectType, TrafficLightState
from .agents import (
    CURRENT_STEP,
    NUM_STEPS,
    AgentTrack,
    appear_late,
    crosswalk_x,
    lane_follower,
    leave_early,
    parked_vehicle,
    sidewalk_y,
    static_object,
    walker,
    with_gap,
)
from .road_network import CROSS_HALF, CROSS_X, HALF_LENGTH, RoadNetwork, build_road_network

_S = TrafficLightState


def _agents(rng: np.random.Generator, net: RoadNetwork) -> tuple[list[AgentTrack], int]:
    """All agents of a scene (local frame) and the index of the SDC among them."""
    lanes = net.lanes
    L = HALF_LENGTH
    sdc_x = rng.uniform(-45.0, -5.0)
    sdc = lane_follower(rng, lanes["east_inner"], sdc_x + L, rng.uniform(3.0, 12.0), rng.uniform(-0.8, 0.8),
                        ObjectType.VEHICLE)
    sdc.valid[:] = True
    agents = [sdc]
    car_lanes = [k for k, l in lanes.items() if l.role in ("car", "turn")]

    def random_car(truck: bool = False) -> AgentTrack:
        lane = lanes[str(rng.choice(car_lanes))]
        # Most cars near the SDC (inside the 80 m grid), some far away (outside it).
        near = rng.random() < 0.8
        s_sdc = float(np.argmin(np.linalg.norm(lane.points - np.array([sdc_x, 0.0]), axis=1))) * 0.5
        s_now = s_sdc + rng.uniform(-35.0, 55.0) if near else rng.uniform(0.0, lane.length)
        top = 7.0 if lane.role == "turn" else 16.0
        speed = 0.0 if rng.random() < 0.1 else rng.uniform(2.0, top)
        return lane_follower(rng, lane, float(np.clip(s_now, 0.0, lane.length)), speed, rng.uniform(-1.5, 1.0),
                             ObjectType.VEHICLE, truck)

    for _ in range(int(rng.integers(8, 20))):
        agents.append(random_car(truck=rng.random() < 0.1))
    for _ in range(int(rng.integers(2, 6))):  # enter the view only in the future: occluded
        agents.append(appear_late(random_car(), int(rng.integers(CURRENT_STEP + 5, 70))))
    for _ in range(int(rng.integers(1, 4))):  # seen in the history, gone before the end
        agents.append(leave_early(random_car(), int(rng.integers(3, 60))))
    for _ in range(int(rng.integers(1, 4))):  # short occlusion, sometimes over the current step
        agents.append(with_gap(random_car(), int(rng.integers(2, 70)), int(rng.integers(2, 15))))
    for _ in range(int(rng.integers(3, 8))):
        side = int(rng.choice([-1, 1]))
        x = sdc_x + rng.uniform(-20.0, 50.0)
        agents.append(parked_vehicle(rng, x, side * (CROSS_HALF + 1.1) - (1.0 if side > 0 else 0.0),
                                     0.0 if side < 0 else np.pi))
    for _ in range(int(rng.integers(3, 10))):
        side = int(rng.choice([-1, 1]))
        start = np.array([sdc_x + rng.uniform(-25.0, 55.0), sidewalk_y(side) + rng.normal(0.0, 0.4)])
        speed = 0.0 if rng.random() < 0.25 else rng.uniform(0.8, 1.7)
        agents.append(walker(rng, start, float(rng.choice([0.0, np.pi])), speed, ObjectType.PEDESTRIAN))
    for _ in range(int(rng.integers(1, 3))):  # crossing at the crosswalk
        side = int(rng.choice([-1, 1]))
        speed = rng.uniform(1.0, 1.6)
        start = np.array([crosswalk_x() + rng.normal(0.0, 0.5), side * CROSS_HALF - side * rng.uniform(0, 4)])
        agents.append(walker(rng, start, -side * np.pi / 2, speed, ObjectType.PEDESTRIAN))
    agents.append(appear_late(  # a pedestrian stepping out from behind parked cars
        walker(rng, np.array([sdc_x + rng.uniform(10.0, 40.0), -CROSS_HALF - 2.0]), np.pi / 2, 1.2,
               ObjectType.PEDESTRIAN),
        int(rng.integers(CURRENT_STEP + 10, 60)),
    ))
    bike = net.lanes["bike_east"]
    for _ in range(int(rng.integers(1, 4))):
        s_now = sdc_x + L + rng.uniform(-30.0, 50.0)
        agents.append(lane_follower(rng, bike, s_now, rng.uniform(2.5, 7.0), rng.uniform(-0.3, 0.3),
                                    ObjectType.CYCLIST))
    if rng.random() < 0.7:
        agents.append(static_object(rng, CROSS_X + rng.uniform(-15.0, 15.0), -CROSS_HALF - rng.uniform(1.0, 3.0)))
    return agents, 0


def _phases(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """int [T] light state per signal group over the scene."""
    t = np.arange(NUM_STEPS)
    c1 = int(rng.integers(15, 60))
    c2 = c1 + int(rng.integers(15, 30))
    if rng.random() < 0.5:
        main = np.select([t < c1, t < c2], [_S.GO, _S.CAUTION], _S.STOP)
        cross = np.where(t < c2 + 10, _S.STOP, _S.GO)
    else:
        main = np.select([t < c1, t < c2], [_S.STOP, _S.GO], _S.CAUTION)
        cross = np.select([t < c1 - 20, t < c1], [_S.GO, _S.CAUTION], _S.STOP)
    arrow = np.select([t < c1, t < c1 + 20], [_S.ARROW_STOP, _S.ARROW_GO], _S.ARROW_CAUTION)
    right = np.where(t < c2, rng.choice([_S.FLASHING_CAUTION, _S.FLASHING_STOP]), _S.UNKNOWN)
    return {"main": main, "cross": cross, "arrow": arrow, "right": right}


def _traffic_lights(rng: np.random.Generator, net: RoadNetwork) -> tuple[TrafficLights, list[tuple]]:
    """Lights in local coordinates: per-step lists of (lane id, state, stop point x, y) and the padded arrays."""
    phases = _phases(rng)
    # The right-turn signal drops out of the log for a while (fewer lane states in those steps).
    missing = np.zeros(NUM_STEPS, bool)
    a = int(rng.integers(0, 60))
    missing[a : a + int(rng.integers(5, 25))] = True
    entries = []
    for group, lane_names in net.signal_groups.items():
        for name in lane_names:
            lane = net.lanes[name]
            pos, _ = lane.at(np.array([net.signal_stops[name]]))
            present = ~missing if group == "right" else np.ones(NUM_STEPS, bool)
            entries.append((lane.feature_id, phases[group], pos[0], present))
    slots = len(entries)
    valid = np.stack([e[3] for e in entries], axis=1)
    # Each step lists its present lights first, in a fixed order (as WOMD's lane_states lists do).
    order = np.argsort(~valid, axis=1, kind="stable")
    lane_ids = np.array([e[0] for e in entries], np.int64)[order]
    states = np.stack([e[1] for e in entries], axis=1).astype(np.int8)[np.arange(NUM_STEPS)[:, None], order]
    stops = np.stack([e[2] for e in entries])[order]
    valid = np.take_along_axis(valid, order, axis=1)
    lane_ids, states = np.where(valid, lane_ids, 0), np.where(valid, states, 0).astype(np.int8)
    stops = np.where(valid[..., None], stops, 0.0)
    return TrafficLights(lane_ids=lane_ids, states=states, stop_points=np.zeros((NUM_STEPS, slots, 3)),
                         valid=valid), stops


class _WorldPose:
    """Local frame -> world frame: rotation, translation and a gently sloped ground for z."""

    def __init__(self, rng: np.random.Generator):
        self.theta = float(rng.uniform(-np.pi, np.pi))
        self.offset = rng.uniform(-9000.0, 9000.0, size=2)
        self.z0 = float(rng.uniform(-200.0, 200.0))
        self.slope = rng.uniform(-0.03, 0.03, size=2)
        c, s = np.cos(self.theta), np.sin(self.theta)
        self.rot = np.array([[c, -s], [s, c]])

    def xy(self, local: np.ndarray) -> np.ndarray:
        return local @ self.rot.T + self.offset

    def ground(self, local: np.ndarray) -> np.ndarray:
        return self.z0 + local @ self.slope

    def heading(self, local_heading: np.ndarray) -> np.ndarray:
        return (local_heading + self.theta + np.pi) % (2 * np.pi) - np.pi


def _map(net: RoadNetwork, pose: _WorldPose) -> MapElements:
    counts = [f.points.shape[0] for f in net.features]
    local = np.concatenate([f.points for f in net.features])
    points = np.concatenate([pose.xy(local), pose.ground(local)[:, None]], axis=1)
    offsets = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    return MapElements(
        ids=np.array([f.feature_id for f in net.features], np.int64),
        kinds=np.array([int(f.kind) for f in net.features], np.int8),
        types=np.array([int(f.rg_type) for f in net.features], np.int16),
        offsets=offsets,
        points=points,
    )


def _tracks(rng: np.random.Generator, agents: list[AgentTrack], pose: _WorldPose) -> Tracks:
    xy = np.stack([a.xy for a in agents])  # [A, T, 2] local
    world = pose.xy(xy)
    size = np.stack([a.size for a in agents]).astype(np.float32)  # [A, T, 3] length, width, height
    valid = np.stack([a.valid for a in agents])
    velocity = np.stack([a.velocity for a in agents]) @ pose.rot.T
    z = pose.ground(xy) + 0.5 * size[..., 2]

    def masked(v: np.ndarray, dtype) -> np.ndarray:
        return np.where(valid, v, 0).astype(dtype)

    ids = rng.choice(np.arange(1, 6000), size=len(agents), replace=False).astype(np.int64)
    return Tracks(
        ids=ids,
        object_types=np.array([int(a.object_type) for a in agents], np.int8),
        x=masked(world[..., 0], np.float64),
        y=masked(world[..., 1], np.float64),
        z=masked(z, np.float64),
        length=masked(size[..., 0], np.float32),
        width=masked(size[..., 1], np.float32),
        height=masked(size[..., 2], np.float32),
        heading=masked(pose.heading(np.stack([a.heading for a in agents])), np.float32),
        velocity_x=masked(velocity[..., 0], np.float32),
        velocity_y=masked(velocity[..., 1], np.float32),
        valid=valid,
    )


def generate_scenario(seed: int, index: int) -> Scenario:
    """Scene `index` of the synthetic set with this seed."""
    rng = np.random.default_rng([seed, index])
    net = build_road_network(rng)
    pose = _WorldPose(rng)
    agents, sdc = _agents(rng, net)
    order = rng.permutation(len(agents))  # the SDC's row is random, as in WOMD files
    agents = [agents[i] for i in order]
    sdc_index = int(np.flatnonzero(order == sdc)[0])
    tracks = _tracks(rng, agents, pose)
    lights, stops_local = _traffic_lights(rng, net)
    stop_points = np.concatenate([pose.xy(stops_local), pose.ground(stops_local)[..., None]], axis=-1)
    lights = TrafficLights(lane_ids=lights.lane_ids, states=lights.states,
                           stop_points=np.where(lights.valid[..., None], stop_points, 0.0), valid=lights.valid)
    full = tracks.valid.all(axis=1) & tracks.of_type(ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.CYCLIST)
    full[sdc_index] = False
    candidates = np.flatnonzero(full)
    predict = np.sort(rng.choice(candidates, size=min(len(candidates), int(rng.integers(1, 9))), replace=False))
    # In track order, as the tf.Example format's per-slot flags give them.
    interest = tracks.ids[np.sort(rng.choice(tracks.num_objects, size=int(rng.integers(0, 3)), replace=False))]
    scenario = Scenario(
        scenario_id=rng.bytes(8).hex(),
        timestamps=np.arange(NUM_STEPS, dtype=np.float64) / 10.0,
        current_time_index=CURRENT_STEP,
        sdc_index=sdc_index,
        tracks=tracks,
        tracks_to_predict=predict.astype(np.int64),
        difficulty=rng.integers(1, 3, size=predict.size).astype(np.int8),
        objects_of_interest=interest.astype(np.int64),
        map=_map(net, pose),
        traffic_lights=lights,
    )
    scenario.validate()
    return scenario


LONG_STEPS = 201  # training_20s: 20 s at 10 Hz


def generate_long_scenario(seed: int, index: int, num_steps: int = LONG_STEPS) -> Scenario:
    """A training_20s-like scene of `num_steps` steps: scene `index` of `seed` (its 91 steps unchanged), every
    track continued at its last velocity, heading and size with its last validity, lights keeping their last state.

    Its first 91 steps are exactly `generate_scenario(seed, index)`.
    """
    base = generate_scenario(seed, index)
    extra = num_steps - base.num_steps
    if extra < 0:
        raise ValueError(f"a long scene needs at least {base.num_steps} steps, got {num_steps}")
    tr, tl = base.tracks, base.traffic_lights
    dt = (np.arange(1, extra + 1, dtype=np.float64) * 0.1)[None, :]
    last = lambda a: np.repeat(a[..., -1:], extra, axis=-1)  # noqa: E731
    valid = last(tr.valid)

    def moved(pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        return np.concatenate([pos, np.where(valid, pos[:, -1:] + vel[:, -1:].astype(np.float64) * dt, 0.0)], axis=1)

    keep = lambda a: np.concatenate([a, np.where(valid, last(a), 0).astype(a.dtype)], axis=1)  # noqa: E731
    tracks = Tracks(
        ids=tr.ids, object_types=tr.object_types, x=moved(tr.x, tr.velocity_x), y=moved(tr.y, tr.velocity_y),
        z=keep(tr.z), length=keep(tr.length), width=keep(tr.width), height=keep(tr.height), heading=keep(tr.heading),
        velocity_x=keep(tr.velocity_x), velocity_y=keep(tr.velocity_y), valid=np.concatenate([tr.valid, valid], 1),
    )
    step = lambda a: np.concatenate([a, np.repeat(a[-1:], extra, axis=0)], axis=0)  # noqa: E731
    lights = TrafficLights(lane_ids=step(tl.lane_ids), states=step(tl.states), stop_points=step(tl.stop_points),
                           valid=step(tl.valid))
    scenario = Scenario(
        scenario_id=base.scenario_id, timestamps=np.arange(num_steps, dtype=np.float64) / 10.0,
        current_time_index=base.current_time_index, sdc_index=base.sdc_index, tracks=tracks,
        tracks_to_predict=base.tracks_to_predict, difficulty=base.difficulty,
        objects_of_interest=base.objects_of_interest, map=base.map, traffic_lights=lights,
    )
    scenario.validate()
    return scenario


def generate_scenarios(n: int, seed: int) -> list[Scenario]:
    """`n` synthetic WOMD-like scenarios, deterministic in `seed` (scene i does not depend on n).

    Raises:
        ValueError: n is negative.
    """
    if n < 0:
        raise ValueError(f"number of scenarios must be >= 0, got {n}")
    return [generate_scenario(seed, i) for i in range(n)]


__all__ = ["LONG_STEPS", "generate_long_scenario", "generate_scenario", "generate_scenarios"]
