"""Occupancy and flow ground truth, cell for cell as Waymo's occupancy_flow_{renderer,grids}.py compute it (SPEC §3).

Each agent box is sampled on a 48 x 16 grid of interior points at the 9 steps the waypoints need
(10, 20, ..., 90); the points are rounded to output cells in float32, in the reference's order of operations.
Observed agents are those valid at any history step (0..10), occluded ones valid at none. Waypoint k = 0..7 covers
step 10 + 10(k+1); its backward flow (dx, dy) in output pixels runs from each point at that step to the same point
10 steps earlier, averaged per cell over every point of every agent of the class; its flow-origin occupancy is
all agents of the class at step 10 + 10k.
"""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioValidationError
from ..scenario import ObjectType, Scenario
from ..schema.grids import (
    AGENT_POINTS_PER_SIDE_LENGTH,
    AGENT_POINTS_PER_SIDE_WIDTH,
    CURRENT_STEP,
    NUM_HISTORY_STEPS,
    NUM_WAYPOINTS,
    OUTPUT_PIXELS_PER_METER,
    OUTPUT_SIZE,
    SDC_COL,
    SDC_ROW,
    STEPS_PER_WAYPOINT,
)
from ..schema.sample import GT_CLASSES, gt_key
from .frames import sdc_frame, world_to_sdc_f32
from .reference_trig import eigen_sincos_f32

GT_OBJECT_TYPES: dict[str, ObjectType] = {
    "vehicles": ObjectType.VEHICLE,
    "pedestrians": ObjectType.PEDESTRIAN,
    "cyclists": ObjectType.CYCLIST,
}

# The steps rendered: the current step and the end of every waypoint, 10, 20, ..., 90.
RENDER_STEPS = CURRENT_STEP + STEPS_PER_WAYPOINT * np.arange(NUM_WAYPOINTS + 1)

_F = np.float32
_CELLS = OUTPUT_SIZE * OUTPUT_SIZE


def _unit_box_points() -> tuple[np.ndarray, np.ndarray]:
    """float32 [48 * 16] (u, v) in [-0.5, 0.5], length index major, computed in float64 then cast (as the reference)."""
    nl, nw = AGENT_POINTS_PER_SIDE_LENGTH, AGENT_POINTS_PER_SIDE_WIDTH
    u = np.arange(nl, dtype=np.float64) * (1.0 / (nl - 1)) - 0.5
    v = np.arange(nw, dtype=np.float64) * (1.0 / (nw - 1)) - 0.5
    return np.repeat(u, nw).astype(_F), np.tile(v, nl).astype(_F)


_UNIT_U, _UNIT_V = _unit_box_points()


def resolve_gt_classes(classes: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The classes ground truth is computed for: vehicles always, plus those asked, in GT_CLASSES order."""
    unknown = sorted(set(classes) - set(GT_CLASSES))
    if unknown:
        raise ValueError(f"unknown ground-truth classes {unknown}; choose from {list(GT_CLASSES)}")
    wanted = {"vehicles", *classes}
    return tuple(c for c in GT_CLASSES if c in wanted)


def box_point_cells(
    scenario: Scenario, agents: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Output-grid cells of the 768 sampled box points of each (agent, step) pair.

    Args:
        scenario: the scene; its SDC defines the frame.
        agents, steps: int [P] track rows and time steps of the pairs.
    Returns:
        col, row: float32 [P, 768] integer-valued cell coordinates (possibly outside [0, 256)).
    """
    tr = scenario.tracks
    frame = sdc_frame(scenario)
    x, y = world_to_sdc_f32(frame, tr.x[agents, steps], tr.y[agents, steps])
    yaw = tr.heading[agents, steps].astype(_F) + frame.angle_f32
    sin_yaw, cos_yaw = eigen_sincos_f32(yaw)
    length = tr.length[agents, steps].astype(_F)
    width = tr.width[agents, steps].astype(_F)
    px = (cos_yaw * length)[:, None] * _UNIT_U - (sin_yaw * width)[:, None] * _UNIT_V + x[:, None]
    py = (sin_yaw * length)[:, None] * _UNIT_U + (cos_yaw * width)[:, None] * _UNIT_V + y[:, None]
    ppm = _F(OUTPUT_PIXELS_PER_METER)
    col = np.round(px * ppm) + _F(SDC_COL)
    row = np.round(-py * ppm) + _F(SDC_ROW)
    return col, row


def _check_timeline(scenario: Scenario) -> None:
    if scenario.current_time_index != CURRENT_STEP or scenario.num_steps <= RENDER_STEPS[-1]:
        src = scenario.source
        raise ScenarioValidationError(
            f"scenario {scenario.scenario_id}: ground truth needs current step {CURRENT_STEP} and "
            f"{RENDER_STEPS[-1] + 1} steps, got current step {scenario.current_time_index} and {scenario.num_steps} steps",
            *((src.path, src.record) if src else (None, None)),
        )


def compute_ground_truth(scenario: Scenario, classes: tuple[str, ...] = ("vehicles",)) -> dict[str, np.ndarray]:
    """Waypoint ground truth of one scene (SPEC §3, §5).

    Args:
        scenario: a scene with 91 steps, current step 10 and a valid SDC at it.
        classes: agent classes besides "vehicles" (always included): "pedestrians", "cyclists".
    Returns:
        For each class c: gt_{c}_observed_occupancy, gt_{c}_occluded_occupancy, gt_{c}_flow_origin_occupancy
        float32 [8, 256, 256] in {0, 1}, and gt_{c}_flow float32 [8, 256, 256, 2] = (dx, dy) in output pixels;
        axes (waypoint, row, col), row 0 at the top (60 m ahead of the SDC).
    Raises:
        ValueError: an unknown class. ScenarioValidationError: no valid SDC, or a scene too short.
    """
    classes = resolve_gt_classes(classes)
    _check_timeline(scenario)
    tr = scenario.tracks
    nc, nk = len(classes), NUM_WAYPOINTS
    class_of_agent = np.full(tr.num_objects, -1, np.int64)
    for ci, c in enumerate(classes):
        class_of_agent[tr.object_types == int(GT_OBJECT_TYPES[c])] = ci

    # Every valid (agent, rendered step) pair of the wanted classes; j indexes RENDER_STEPS.
    valid = tr.valid[:, RENDER_STEPS] & (class_of_agent >= 0)[:, None]
    agent, j = np.nonzero(valid)
    pair_of = np.full(valid.shape, -1, np.int64)
    pair_of[agent, j] = np.arange(agent.size)
    col, row = box_point_cells(scenario, agent, RENDER_STEPS[j])
    inside = (col >= 0) & (col < OUTPUT_SIZE) & (row >= 0) & (row < OUTPUT_SIZE)
    cell = np.where(inside, row * OUTPUT_SIZE + col, 0).astype(np.int64)

    cls = class_of_agent[agent]
    observed = tr.valid[agent, :NUM_HISTORY_STEPS].any(axis=1)
    # Occupancy planes, [class, {observed, occluded, flow origin}, waypoint]; a pair at step j is waypoint j-1's
    # observed or occluded occupancy and waypoint j's flow-origin occupancy.
    occ = np.zeros(nc * 3 * nk * _CELLS, np.bool_)
    end = j >= 1
    plane = (cls * 3 + np.where(observed, 0, 1)) * nk + (j - 1)
    occ[(plane[end, None] * _CELLS + cell[end])[inside[end]]] = True
    start = j < nk
    plane = (cls * 3 + 2) * nk + j
    occ[(plane[start, None] * _CELLS + cell[start])[inside[start]]] = True
    occ = occ.reshape(nc, 3, nk, OUTPUT_SIZE, OUTPUT_SIZE).astype(_F)

    # Backward flow of every point valid at both ends of a waypoint and inside the grid at its end.
    cur = pair_of[agent[end], j[end]]
    prev = pair_of[agent[end], j[end] - 1]
    both = prev >= 0
    cur, prev = cur[both], prev[both]
    keep = inside[cur]
    flat = ((cls[cur] * nk + j[cur] - 1)[:, None] * _CELLS + cell[cur])[keep]
    dx = (col[prev] - col[cur])[keep]
    dy = (row[prev] - row[cur])[keep]
    size = nc * nk * _CELLS
    count = np.bincount(flat, minlength=size).astype(_F)
    flow = np.zeros((size, 2), _F)
    hit = count > 0
    # Sums of integers are exact; dividing in float32 rounds as the reference's divide_no_nan does.
    flow[hit, 0] = np.bincount(flat, weights=dx, minlength=size)[hit].astype(_F) / count[hit]
    flow[hit, 1] = np.bincount(flat, weights=dy, minlength=size)[hit].astype(_F) / count[hit]
    flow = flow.reshape(nc, nk, OUTPUT_SIZE, OUTPUT_SIZE, 2)

    out: dict[str, np.ndarray] = {}
    for ci, c in enumerate(classes):
        out[gt_key(c, "observed_occupancy")] = occ[ci, 0]
        out[gt_key(c, "occluded_occupancy")] = occ[ci, 1]
        out[gt_key(c, "flow_origin_occupancy")] = occ[ci, 2]
        out[gt_key(c, "flow")] = flow[ci]
    return out
