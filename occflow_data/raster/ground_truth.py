"""Occupancy and flow ground truth, cell for cell as Waymo's occupancy_flow_{renderer,grids}.py compute it (SPEC §3).

Each agent box is sampled on a 48 x 16 grid of interior points at the steps the waypoints need (the scene's
timeline, schema/timeline.py: WOMD's 10, 20, ..., 90; Argoverse 2's 49, 59, ..., 109); the points are rounded to
output cells in float32, in the reference's order of operations. Observed agents are those valid at any of the
steps the inputs read (WOMD: the history 0..10), occluded ones valid at none. Waypoint k = 0..K-1 covers step
current + 10(k+1); its backward flow (dx, dy) in output pixels runs from each point at that step to the same point
10 steps earlier, averaged per cell over every point of every agent of the class; its flow-origin occupancy is
all agents of the class at step current + 10k.
"""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioValidationError
from ..scenario import ObjectType, Scenario
from ..schema.grids import (
    AGENT_POINTS_PER_SIDE_LENGTH,
    AGENT_POINTS_PER_SIDE_WIDTH,
    OUTPUT_PIXELS_PER_METER,
    OUTPUT_SIZE,
    SDC_COL,
    SDC_ROW,
)
from ..schema.sample import GT_CLASSES, gt_key
from ..schema.timeline import WOMD
from .frames import sdc_frame, world_to_sdc, world_to_sdc_f32
from .reference_trig import eigen_sincos_f32

GT_OBJECT_TYPES: dict[str, ObjectType] = {
    "vehicles": ObjectType.VEHICLE,
    "pedestrians": ObjectType.PEDESTRIAN,
    "cyclists": ObjectType.CYCLIST,
}

# The steps rendered for a WOMD scene: the current step and the end of every waypoint, 10, 20, ..., 90 (a scene's
# own are scenario.timeline.render_steps).
RENDER_STEPS = WOMD.render_steps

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


def box_point_cells(scenario: Scenario, agents: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Output-grid cells of the 768 sampled box points of each (agent, step) pair.

    Args:
        scenario: the scene; its SDC defines the frame.
        agents, steps: int [P] track rows and time steps of the pairs.
    Returns:
        col, row: int32 [P, 768] cell coordinates, possibly outside [0, 256).
    """
    tr = scenario.tracks
    frame = sdc_frame(scenario)
    x, y = world_to_sdc_f32(frame, tr.x[agents, steps], tr.y[agents, steps])
    yaw = tr.heading[agents, steps].astype(_F) + frame.angle_f32
    sin_yaw, cos_yaw = eigen_sincos_f32(yaw)
    length = tr.length[agents, steps].astype(_F)
    width = tr.width[agents, steps].astype(_F)
    ppm = _F(OUTPUT_PIXELS_PER_METER)
    # px = (cos * L * u - sin * W * v) + x, py = (sin * L * u + cos * W * v) + y, evaluated in place, left to right.
    tmp = np.multiply((sin_yaw * width)[:, None], _UNIT_V)
    p = np.multiply((cos_yaw * length)[:, None], _UNIT_U)
    p -= tmp
    p += x[:, None]
    p *= ppm
    np.rint(p, out=p)
    p += _F(SDC_COL)
    col = p.astype(np.int32)
    np.multiply((cos_yaw * width)[:, None], _UNIT_V, out=tmp)
    np.multiply((sin_yaw * length)[:, None], _UNIT_U, out=p)
    p += tmp
    p += y[:, None]
    p *= -ppm  # == (-py) * ppm exactly
    np.rint(p, out=p)
    p += _F(SDC_ROW)
    row = p.astype(np.int32)
    return col, row


def may_touch_grid(scenario: Scenario, agents: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Conservative bool [P]: False only where every sampled point of the pair's box falls outside the output grid."""
    tr = scenario.tracks
    x, y = world_to_sdc(sdc_frame(scenario), tr.x[agents, steps], tr.y[agents, steps])
    ppm = OUTPUT_PIXELS_PER_METER
    # Box points lie within half the diagonal of the centre; 2 px more cover rounding and float32 error.
    reach = 0.5 * np.hypot(tr.length[agents, steps], tr.width[agents, steps]) * ppm + 2.0
    cx, cy = x * ppm + SDC_COL, -y * ppm + SDC_ROW
    lo, hi = -0.5, OUTPUT_SIZE - 0.5
    return (cx + reach >= lo) & (cx - reach <= hi) & (cy + reach >= lo) & (cy - reach <= hi)


def _check_timeline(scenario: Scenario) -> np.ndarray:
    """The scene's render steps; ScenarioValidationError if it is too short for them."""
    t = scenario.timeline
    steps = t.render_steps
    if scenario.current_time_index != t.current_step or scenario.num_steps <= steps[-1]:
        src = scenario.source
        raise ScenarioValidationError(
            f"scenario {scenario.scenario_id}: ground truth needs current step {t.current_step} and "
            f"{steps[-1] + 1} steps, got current step {scenario.current_time_index} and "
            f"{scenario.num_steps} steps",
            *(src.location()[:2] if src else ()),
        )
    return steps


def compute_ground_truth(scenario: Scenario, classes: tuple[str, ...] = ("vehicles",)) -> dict[str, np.ndarray]:
    """Waypoint ground truth of one scene (SPEC §3, §5); see ground_truth_with_fractions for the arguments."""
    return ground_truth_with_fractions(scenario, classes)[0]


def ground_truth_with_fractions(
    scenario: Scenario, classes: tuple[str, ...] = ("vehicles",)
) -> tuple[dict[str, np.ndarray], dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Waypoint ground truth of one scene (SPEC §3, §5), and each flow as the integer fractions it was divided from.

    Args:
        scenario: a scene with its timeline's full layout (WOMD: 91 steps, current step 10; Argoverse 2: 110 steps,
            current step 49) and a valid SDC at the current step.
        classes: agent classes besides "vehicles" (always included): "pedestrians", "cyclists".
    Returns:
        For each class c: gt_{c}_observed_occupancy, gt_{c}_occluded_occupancy, gt_{c}_flow_origin_occupancy
        float32 [K, 256, 256] in {0, 1}, and gt_{c}_flow float32 [K, 256, 256, 2] = (dx, dy) in output pixels;
        K = scenario.timeline.num_waypoints (8 for WOMD); axes (waypoint, row, col), row 0 at the top (60 m ahead
        of the SDC).
        Fractions, per flow key: (cells int64 [n] flat indices into [K, 256, 256] with flow, ascending; den int64 [n]
        points counted there; num float64 [2, n] their summed integer dx, dy): flow there is float32(num / den).
    Raises:
        ValueError: an unknown class. ScenarioValidationError: no valid SDC, or a scene too short.
    """
    classes = resolve_gt_classes(classes)
    render_steps = _check_timeline(scenario)
    tr = scenario.tracks
    nc, nk = len(classes), scenario.timeline.num_waypoints
    class_of_agent = np.full(tr.num_objects, -1, np.int64)
    for ci, c in enumerate(classes):
        class_of_agent[tr.object_types == int(GT_OBJECT_TYPES[c])] = ci

    # The valid (agent, rendered step) pairs of the wanted classes whose box may reach the grid, plus the pair one
    # waypoint earlier of each (its points are where their flow comes from); j indexes render_steps.
    valid = tr.valid[:, render_steps] & (class_of_agent >= 0)[:, None]
    agent, j = np.nonzero(valid)
    near = np.zeros(valid.shape, np.bool_)
    near[agent, j] = may_touch_grid(scenario, agent, render_steps[j])
    need = near.copy()
    need[:, :-1] |= near[:, 1:]
    agent, j = np.nonzero(need & valid)
    # Ordered by class, then step: consecutive points then scatter into the same plane (cache-friendly).
    order = np.lexsort((agent, j, class_of_agent[agent]))
    agent, j = agent[order], j[order]
    pair_of = np.full(valid.shape, -1, np.int64)
    pair_of[agent, j] = np.arange(agent.size)
    col, row = box_point_cells(scenario, agent, render_steps[j])
    inside = ((col | row) >> 8) == 0
    cell = (row << 8) | col  # the cell's index in its 256 x 256 plane, where inside

    # Occupancy: one plane per (class, observed or occluded, rendered step); points off the grid go to a trash slot.
    # Waypoint k's observed and occluded occupancy are step k+1's planes, its flow origin step k's two together.
    cls = class_of_agent[agent]
    occluded = ~tr.valid[agent, scenario.timeline.input_steps].any(axis=1)
    plane = (cls * 2 + occluded) * (nk + 1) + j
    trash = nc * 2 * (nk + 1) * _CELLS
    seen = np.zeros(trash + 1, np.bool_)
    seen[np.where(inside, plane[:, None] * _CELLS + cell, trash)] = True
    seen = seen[:trash].reshape(nc, 2, nk + 1, OUTPUT_SIZE, OUTPUT_SIZE)

    # Backward flow of every point valid at both ends of a waypoint and inside the grid at its end.
    later = j >= 1
    cur = pair_of[agent[later], j[later]]
    prev = pair_of[agent[later], j[later] - 1]
    cur, prev = cur[prev >= 0], prev[prev >= 0]
    trash = nc * nk * _CELLS
    flat = np.where(inside[cur], ((cls[cur] * nk + j[cur] - 1) * _CELLS)[:, None] + cell[cur], trash).ravel()
    # Number the cells that get flow, then sum per number: small bincounts instead of grid-sized ones.
    used = np.zeros(trash + 1, np.bool_)
    used[flat] = True
    hit = np.flatnonzero(used[:trash])
    number = np.full(trash + 1, hit.size, np.int32)
    number[hit] = np.arange(hit.size, dtype=np.int32)
    ids = number[flat]
    n = np.bincount(ids, minlength=hit.size + 1)[:-1]
    flow = np.zeros((trash, 2), _F)
    totals = []
    for axis, (pos, at) in enumerate(((col, hit & 0xFF), (row, (hit >> 8) & 0xFF))):
        # Every point counted in a cell is at that cell at the later step, so sum(dx) = sum(earlier col) - n * col.
        total = np.bincount(ids, weights=pos[prev].ravel(), minlength=hit.size + 1)[:-1] - n * at
        # Integer sums are exact; the float64 quotient rounds to the float32 one (53 >= 2 * 24 + 2 bits), which is
        # what the reference's float32 divide_no_nan gives.
        flow[hit, axis] = total / n
        totals.append(total)
    flow = flow.reshape(nc, nk, OUTPUT_SIZE, OUTPUT_SIZE, 2)

    out: dict[str, np.ndarray] = {}
    fractions: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    per_class = nk * _CELLS
    for ci, c in enumerate(classes):
        lo, hi = np.searchsorted(hit, [ci * per_class, (ci + 1) * per_class])
        fractions[gt_key(c, "flow")] = (hit[lo:hi] - ci * per_class, n[lo:hi], np.stack(totals)[:, lo:hi])
        out[gt_key(c, "observed_occupancy")] = seen[ci, 0, 1:].astype(_F)
        out[gt_key(c, "occluded_occupancy")] = seen[ci, 1, 1:].astype(_F)
        out[gt_key(c, "flow_origin_occupancy")] = (seen[ci, 0, :-1] | seen[ci, 1, :-1]).astype(_F)
        out[gt_key(c, "flow")] = flow[ci]
    return out, fractions
