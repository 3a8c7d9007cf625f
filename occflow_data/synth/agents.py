"""Synthetic agent trajectories in the road network's local frame: lane followers, parked cars, pedestrians,
cyclists, static objects, and validity patterns (late entry = occluded, early exit, gaps)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..schema.womd import ObjectType
from .road_network import CROSS_HALF, CROSS_X, Lane

from ..schema.timeline import WOMD, Timeline

NUM_STEPS = WOMD.num_steps
CURRENT_STEP = WOMD.current_step
DT = 1.0 / WOMD.steps_per_second


def step_times(timeline: Timeline) -> np.ndarray:
    """float64 [T]: seconds of every step of a full scene of `timeline`, relative to its current step."""
    return (np.arange(timeline.num_steps, dtype=np.float64) - timeline.current_step) * (1.0 / timeline.steps_per_second)


TIMES = step_times(WOMD)  # the WOMD scenes' steps; every agent function takes another timeline's `times`

# Box sizes (length, width, height) ranges per type.
_SIZES = {
    ObjectType.VEHICLE: ((4.0, 5.3), (1.75, 2.1), (1.4, 1.9)),
    ObjectType.PEDESTRIAN: ((0.5, 1.0), (0.5, 0.9), (1.5, 1.9)),
    ObjectType.CYCLIST: ((1.6, 2.0), (0.6, 0.9), (1.6, 1.9)),
    ObjectType.OTHER: ((0.4, 1.2), (0.4, 1.2), (0.6, 1.2)),
}


@dataclass
class AgentTrack:
    """One agent over T steps, local frame: xy [T, 2], heading [T], velocity [T, 2], size [T, 3], valid [T]."""

    object_type: ObjectType
    xy: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    size: np.ndarray
    valid: np.ndarray


def _box_size(rng: np.random.Generator, object_type: ObjectType, truck: bool = False, steps: int = NUM_STEPS
              ) -> np.ndarray:
    """Per-step box sizes [T, 3]: a base size with the small frame-to-frame noise of tracked boxes."""
    ranges = ((8.0, 12.5), (2.4, 2.6), (3.0, 3.8)) if truck else _SIZES[object_type]
    base = np.array([rng.uniform(lo, hi) for lo, hi in ranges])
    return base * (1.0 + rng.normal(0.0, 0.004, size=(steps, 3)))


def _profile(v0: float, accel: float, times: np.ndarray = TIMES) -> tuple[np.ndarray, np.ndarray]:
    """Arc length offset from the current step and speed [T] for constant acceleration, never reversing."""
    t_zero = -v0 / accel if accel != 0 else None  # when the speed would cross zero
    t_lo = t_zero if accel > 0 else -np.inf
    t_hi = t_zero if accel < 0 else np.inf
    tc = np.clip(times, t_lo, t_hi)
    return v0 * tc + 0.5 * accel * tc**2, np.maximum(v0 + accel * tc, 0.0)


def lane_follower(
    rng: np.random.Generator, lane: Lane, s_now: float, v0: float, accel: float, object_type: ObjectType,
    truck: bool = False, times: np.ndarray = TIMES,
) -> AgentTrack:
    """An agent driving along `lane`, at arc length s_now and speed v0 at the current step; invalid off the lane."""
    ds, _ = _profile(v0, accel, times)
    s = s_now + ds
    pos, tan = lane.at(s)
    lateral = rng.normal(0.0, 0.15)
    normal = np.stack([-tan[:, 1], tan[:, 0]], axis=-1)
    xy = pos + lateral * normal
    on_lane = (s >= 0.0) & (s <= lane.length)
    return AgentTrack(
        object_type=object_type,
        xy=xy,
        heading=np.arctan2(tan[:, 1], tan[:, 0]),
        velocity=np.gradient(xy, DT, axis=0),  # the motion itself, lateral offset on curves included
        size=_box_size(rng, object_type, truck, len(times)),
        valid=on_lane,
    )


def parked_vehicle(rng: np.random.Generator, x: float, y: float, heading: float, times: np.ndarray = TIMES
                   ) -> AgentTrack:
    """A parked car: zero velocity, a few centimetres of position jitter like real tracked boxes."""
    n = len(times)
    xy = np.array([x, y]) + rng.normal(0.0, 0.01, size=(n, 2))
    return AgentTrack(
        object_type=ObjectType.VEHICLE,
        xy=xy,
        heading=np.full(n, heading) + rng.normal(0.0, 0.003, n),
        velocity=np.zeros((n, 2)),
        size=_box_size(rng, ObjectType.VEHICLE, steps=n),
        valid=np.ones(n, bool),
    )


def walker(
    rng: np.random.Generator, start: np.ndarray, direction: float, speed: float, object_type: ObjectType,
    times: np.ndarray = TIMES,
) -> AgentTrack:
    """A pedestrian (or a cyclist off-lane) moving in a straight line at constant speed; speed 0 = standing."""
    d = np.array([np.cos(direction), np.sin(direction)])
    xy = start + (speed * times)[:, None] * d
    n = len(times)
    return AgentTrack(
        object_type=object_type,
        xy=xy,
        heading=np.full(n, direction),
        velocity=np.broadcast_to(speed * d, (n, 2)).copy(),
        size=_box_size(rng, object_type, steps=n),
        valid=np.ones(n, bool),
    )


def static_object(rng: np.random.Generator, x: float, y: float, times: np.ndarray = TIMES) -> AgentTrack:
    """An OTHER-type object (a bin, a cone) standing still."""
    return walker(rng, np.array([x, y]), float(rng.uniform(-np.pi, np.pi)), 0.0, ObjectType.OTHER, times)


def appear_late(agent: AgentTrack, first_step: int) -> AgentTrack:
    """Valid only from `first_step` (> CURRENT_STEP): never seen in the history, i.e. an occluded agent."""
    agent.valid[:first_step] = False
    return agent


def leave_early(agent: AgentTrack, last_step: int) -> AgentTrack:
    """Valid only up to `last_step` (it drives out of sensor range)."""
    agent.valid[last_step + 1 :] = False
    return agent


def with_gap(agent: AgentTrack, start: int, length: int) -> AgentTrack:
    """Invalid for `length` steps from `start` (a short occlusion)."""
    agent.valid[start : start + length] = False
    return agent


def sidewalk_y(side: int) -> float:
    """Local y of the sidewalk on the south (-1) or north (+1) side of the main road."""
    return side * (CROSS_HALF + 2.5) - (1.0 if side > 0 else 0.0)


def crosswalk_x() -> float:
    """Local x of the crosswalk's centre line."""
    return CROSS_X - CROSS_HALF + 2.0 - 4.0
