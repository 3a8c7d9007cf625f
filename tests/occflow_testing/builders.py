"""Named tiny scenario builders for tests: agents, lanes and traffic lights placed exactly, 91 steps, current = 10.

Every builder returns a canonical Scenario whose SDC (track row 0) stands at the world origin facing world +x
unless told otherwise, so SDC-frame coordinates are x' = -y, y' = x (the SDC faces up in the raster).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from occflow_data.scenario import MapElements, MapKind, ObjectType, RoadgraphType, Scenario, TrafficLights, Tracks
from occflow_data.schema.womd import TrafficLightState

NUM_STEPS = 91
CURRENT = 10


@dataclass
class Agent:
    """One track; scalars hold for every step, [91] arrays give one value per step."""

    x: float | np.ndarray = 0.0
    y: float | np.ndarray = 0.0
    yaw: float | np.ndarray = 0.0
    length: float = 4.5
    width: float = 2.0
    height: float = 1.5
    z: float | np.ndarray = 0.0
    vx: float | np.ndarray = 0.0
    vy: float | np.ndarray = 0.0
    object_type: ObjectType = ObjectType.VEHICLE
    valid: bool | np.ndarray = True
    track_id: int | None = None


@dataclass
class MapElement:
    """One map element: world points [n, 3] (or [n, 2], z = 0)."""

    kind: MapKind
    rtype: RoadgraphType
    points: np.ndarray
    element_id: int | None = None


@dataclass
class Light:
    """A traffic light controlling lane `lane_id`, in `state` at every step."""

    lane_id: int
    state: TrafficLightState
    stop_point: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _per_step(v, dtype) -> np.ndarray:
    return np.broadcast_to(np.asarray(v, dtype), (NUM_STEPS,)).copy()


def make_scenario(
    agents: list[Agent],
    elements: list[MapElement] = (),
    lights: list[Light] = (),
    sdc_index: int = 0,
    scenario_id: str = "builder",
) -> Scenario:
    """A Scenario from explicit agents, map elements and traffic lights."""
    per = lambda name, dtype: np.stack([_per_step(getattr(a, name), dtype) for a in agents])  # noqa: E731
    tracks = Tracks(
        ids=np.array([a.track_id if a.track_id is not None else 100 + i for i, a in enumerate(agents)], np.int64),
        object_types=np.array([int(a.object_type) for a in agents], np.int8),
        x=per("x", np.float64),
        y=per("y", np.float64),
        z=per("z", np.float64),
        length=per("length", np.float32),
        width=per("width", np.float32),
        height=per("height", np.float32),
        heading=per("yaw", np.float32),
        velocity_x=per("vx", np.float32),
        velocity_y=per("vy", np.float32),
        valid=per("valid", np.bool_),
    )
    if elements:
        pts = [np.asarray(e.points, np.float64) for e in elements]
        pts = [np.concatenate([p, np.zeros((len(p), 1))], 1) if p.shape[1] == 2 else p for p in pts]
        m = MapElements(
            ids=np.array(
                [e.element_id if e.element_id is not None else 1000 + i for i, e in enumerate(elements)], np.int64
            ),
            kinds=np.array([int(e.kind) for e in elements], np.int8),
            types=np.array([int(e.rtype) for e in elements], np.int16),
            offsets=np.concatenate([[0], np.cumsum([len(p) for p in pts])]).astype(np.int64),
            points=np.concatenate(pts).astype(np.float64),
        )
    else:
        m = MapElements.empty()
    if lights:
        n = len(lights)
        tl = TrafficLights(
            lane_ids=np.tile(np.array([l.lane_id for l in lights], np.int64), (NUM_STEPS, 1)),
            states=np.tile(np.array([int(l.state) for l in lights], np.int8), (NUM_STEPS, 1)),
            stop_points=np.tile(np.array([l.stop_point for l in lights], np.float64), (NUM_STEPS, 1, 1)),
            valid=np.ones((NUM_STEPS, n), np.bool_),
        )
    else:
        tl = TrafficLights.empty(NUM_STEPS)
    s = Scenario(
        scenario_id=scenario_id,
        timestamps=np.arange(NUM_STEPS, dtype=np.float64) * 0.1,
        current_time_index=CURRENT,
        sdc_index=sdc_index,
        tracks=tracks,
        tracks_to_predict=np.zeros(0, np.int64),
        difficulty=np.zeros(0, np.int8),
        objects_of_interest=np.zeros(0, np.int64),
        map=m,
        traffic_lights=tl,
    )
    s.validate()
    return s


def sdc(length: float = 4.5, width: float = 2.0, **kw) -> Agent:
    """The self-driving car at the world origin facing world +x (override any field)."""
    return Agent(length=length, width=width, track_id=kw.pop("track_id", 1), **kw)


def sdc_only(length: float = 4.5, width: float = 2.0, **kw) -> Scenario:
    """Just the SDC at the origin facing +x."""
    return make_scenario([sdc(length, width, **kw)])


def one_vehicle_at(x: float, y: float, yaw: float, length: float = 4.5, width: float = 2.0, **kw) -> Scenario:
    """The SDC (a small 1 m box at the origin) plus one vehicle at world (x, y) with heading `yaw`."""
    return make_scenario([sdc(1.0, 1.0), Agent(x=x, y=y, yaw=yaw, length=length, width=width, **kw)])


def two_overlapping_agents() -> Scenario:
    """SDC at the origin; a vehicle 10 m ahead (4 x 2 m, z 1, vx 2) and a 1 x 1 m pedestrian standing on its
    rear half 9 m ahead (z 3, vx 0.5), so the pedestrian is the nearer of the two."""
    return make_scenario(
        [
            sdc(1.0, 1.0),
            Agent(x=10.0, y=0.0, length=4.0, width=2.0, height=1.5, z=1.0, vx=2.0),
            Agent(x=9.0, y=0.0, length=1.0, width=1.0, height=1.8, z=3.0, vx=0.5, object_type=ObjectType.PEDESTRIAN),
        ]
    )


def straight_lane(
    start: tuple[float, float] = (-20.0, 0.0),
    end: tuple[float, float] = (40.0, 0.0),
    step_m: float = 0.5,
    element_id: int = 7,
    rtype: RoadgraphType = RoadgraphType.LANE_SURFACE_STREET,
) -> MapElement:
    """A straight lane centre line from `start` to `end` (world), sampled every `step_m` like WOMD polylines."""
    n = int(round(np.hypot(end[0] - start[0], end[1] - start[1]) / step_m)) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.asarray(start) * (1 - t) + np.asarray(end) * t
    return MapElement(MapKind.LANE, rtype, pts, element_id)


def crosswalk(x0: float, y0: float, x1: float, y1: float, element_id: int = 50) -> MapElement:
    """An axis-aligned crosswalk polygon (world rectangle)."""
    pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)
    return MapElement(MapKind.CROSSWALK, RoadgraphType.CROSSWALK, pts, element_id)


def stop_sign(x: float, y: float, element_id: int = 60) -> MapElement:
    """A stop sign at world (x, y)."""
    return MapElement(MapKind.STOP_SIGN, RoadgraphType.STOP_SIGN, np.array([[x, y]], np.float64), element_id)


def two_lanes_one_light(state: TrafficLightState = TrafficLightState.STOP) -> Scenario:
    """SDC on lane 7 (along world +x); a parallel lane 8 at y = 10; a light in `state` controls lane 8 only."""
    return make_scenario(
        [sdc()],
        elements=[straight_lane(element_id=7), straight_lane((-20.0, 10.0), (40.0, 10.0), element_id=8)],
        lights=[Light(lane_id=8, state=state, stop_point=(30.0, 10.0, 0.0))],
    )
