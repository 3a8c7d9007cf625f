"""The 98-channel 2D input raster (SPEC §5): agents per history step, their attributes, and the road.

Conventions (all channels [H, W], row down, col right, the SDC at the grid's SDC cell facing up):
- Agents are the tracks of type VEHICLE (vehicle channels) and PEDESTRIAN or CYCLIST (pedestrian+cyclist
  channels); UNSET and OTHER tracks are not drawn anywhere. An agent is drawn at a history step only where it is
  valid there, as its filled oriented box (length along the heading, width across it).
- History channel t (0..10) is scenario step current_time_index - 10 + t, so t = 10 is the current step.
- Attribute channels hold physical values, never clipped: z relative to the SDC's current z (m), velocity x', y'
  in the SDC frame (m/s), speed = |velocity| (m/s), width, height, length (m). 0 where no agent is drawn.
- Overlap rule (attribute channels): at each step agents are drawn in order of decreasing distance of their centre
  from the SDC's current position, so the nearest agent's value wins a shared pixel; on equal distance the higher
  track index wins. Occupancy channels are the union of all boxes of their class.
- Width, height, length come from each agent's latest valid state up to the current step and are drawn in that
  state's footprint (the current one when the agent is valid now), with the same overlap rule.
- Road: polylines (lanes, road lines, road edges, unknown kinds) are drawn RasterConfig.line_width_m wide,
  crosswalks, speed bumps and driveways are filled polygons, stop signs are discs of stop_sign_radius_m.
  Channel 69 holds every element, 70..86 one roadgraph type each (UNDEFINED/UNKNOWN types only in 69), 87..95
  the lanes controlled by a traffic light in each state at the current step (lanes found by their MapElements id;
  a light whose lane is not in the map draws nothing), 96/97 cos/sin of the lane direction in the SDC frame on
  lane centre lines (where lanes cross, the later map element wins).
- Agent coordinates are cast to float32 first (the precision of the tf.Example format), so a scene read from
  either record format gives identical agent channels; the map is transformed in float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioValidationError
from ..schema import channels as ch
from ..schema.grids import NUM_HISTORY_STEPS, GridPreset
from ..scenario import MapKind, ObjectType, Scenario
from ..schema.womd import POLYGON_KINDS
from . import drawing
from .config import RasterConfig
from .frames import SdcFrame, rotate_vectors, world_to_sdc

_POLYLINE_KINDS = frozenset({MapKind.LANE, MapKind.ROAD_LINE, MapKind.ROAD_EDGE, MapKind.UNKNOWN})


@dataclass(frozen=True)
class InputLayers:
    """Everything drawn for one scenario at one grid; input_3d is built from these without drawing again.

    Fields:
        input_2d: float32 [98, H, W], channels as schema.channels.INPUT_2D_CHANNELS.
        agent_occupancy: uint8 [3, 11, H, W] 0/1 occupancy of vehicles, pedestrians, cyclists per history step.
        road_groups: uint8 [3, H, W] 0/1 masks of lanes (road centre), road edges, and all other road elements.
    """

    input_2d: np.ndarray
    agent_occupancy: np.ndarray
    road_groups: np.ndarray


def agent_frame(scenario: Scenario) -> SdcFrame:
    """The SDC frame from the float32-cast SDC pose (as the tf.Example format stores it)."""
    i, t = scenario.sdc_index, scenario.current_time_index
    tr = scenario.tracks
    if not (0 <= i < tr.num_objects) or not tr.valid[i, t]:
        raise _invalid(scenario, f"no valid SDC at the current step (sdc_index={i})")
    f32 = lambda a: float(np.float32(a[i, t]))  # noqa: E731
    return SdcFrame(f32(tr.x), f32(tr.y), f32(tr.z), f32(tr.heading))


def _invalid(scenario: Scenario, reason: str) -> ScenarioValidationError:
    src = scenario.source
    return ScenarioValidationError(
        f"scenario {scenario.scenario_id}: {reason}", *(src.location() if src else ()))


def _history(scenario: Scenario) -> slice:
    cur = scenario.current_time_index
    if cur < NUM_HISTORY_STEPS - 1 or cur >= scenario.num_steps:
        raise _invalid(scenario, f"current_time_index {cur} leaves no {NUM_HISTORY_STEPS} history steps")
    return slice(cur - NUM_HISTORY_STEPS + 1, cur + 1)


@dataclass(frozen=True)
class AgentBoxes:
    """The agent boxes of one scenario in drawing order, with the values they carry (what both the dense 2D input
    and the compact layers are drawn from).

    Fields:
        classes: int64 [A] 0 vehicle, 1 pedestrian, 2 cyclist, of each drawn track (A = VEHICLE, PEDESTRIAN and
            CYCLIST tracks, in track order; agent a is track `rows[a]`).
        rows: int64 [A] their track indices.
        values: float64 [A, 11, 4] (z, vx', vy', speed) per history step.
        fixed: int32 [A, 11, 4, 2] fixed-point box corners per history step.
        orders: per history step, int64 indices of the agents drawn then, farthest from the SDC first.
        size_order: int64 agents drawn in the box-size channels, farthest first; size_at: their latest valid step.
        sizes: float64 [len(size_order), 3] (width, height, length) at that step.
    """

    classes: np.ndarray
    rows: np.ndarray
    values: np.ndarray
    fixed: np.ndarray
    orders: tuple[np.ndarray, ...]
    size_order: np.ndarray
    size_at: np.ndarray
    sizes: np.ndarray


AGENT_CLASSES = (ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.CYCLIST)


def agent_boxes(scenario: Scenario, grid: GridPreset, frame: SdcFrame) -> AgentBoxes:
    """Boxes, values and drawing order of every drawn agent (see the module docstring for the rules)."""
    tr = scenario.tracks
    hist = _history(scenario)
    drawn = tr.of_type(*AGENT_CLASSES)
    rows = np.flatnonzero(drawn)
    valid = tr.valid[rows, hist]
    f32 = lambda a: a[rows, hist].astype(np.float32).astype(np.float64)  # noqa: E731
    x, y = world_to_sdc(frame, f32(tr.x), f32(tr.y))
    z = f32(tr.z) - frame.z
    yaw = f32(tr.heading) + frame.angle
    vx, vy = rotate_vectors(frame, f32(tr.velocity_x), f32(tr.velocity_y))
    speed = np.hypot(f32(tr.velocity_x), f32(tr.velocity_y))
    length, width, height = f32(tr.length), f32(tr.width), f32(tr.height)
    values = np.stack([z, vx, vy, speed, x, y, yaw, length, width, height], axis=-1)
    if not np.isfinite(values[valid]).all():
        a, t = np.argwhere(valid & ~np.isfinite(values).all(-1))[0]
        raise _invalid(scenario, f"non-finite state of track {int(tr.ids[rows[a]])} at step {hist.start + int(t)}")

    affine = grid.sdc_frame_to_pixel()
    corners = drawing.box_corners_px(affine, x, y, yaw, length, width)  # [A, 11, 4, 2]
    size = grid.input_size
    lo, hi = corners.min(axis=-2), corners.max(axis=-2)
    in_view = valid & (hi[..., 0] >= -1) & (hi[..., 1] >= -1) & (lo[..., 0] <= size) & (lo[..., 1] <= size)
    fixed = drawing.to_fixed(corners)
    dist = np.hypot(x, y)
    type_rank = {int(c): k for k, c in enumerate(AGENT_CLASSES)}
    cls = np.array([type_rank[int(v)] for v in tr.object_types[rows]], dtype=np.int64)
    orders = tuple(_draw_order(in_view[:, t], dist[:, t]) for t in range(NUM_HISTORY_STEPS))

    # Box size from the latest valid history state, drawn in that state's footprint.
    any_valid = valid.any(axis=1)
    last = NUM_HISTORY_STEPS - 1 - np.argmax(valid[:, ::-1], axis=1)
    a_idx = np.arange(len(rows))
    last_in_view = in_view[a_idx, last] & any_valid
    size_order = _draw_order(last_in_view, dist[a_idx, last])
    at = last[size_order]
    sizes = np.stack([width[size_order, at], height[size_order, at], length[size_order, at]], axis=-1)
    return AgentBoxes(cls, rows, values[..., :4], fixed, orders, size_order, at, sizes)


_OCC_CHANNELS = (ch.VEHICLE_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.start)


def _draw_agents(boxes: AgentBoxes, out: np.ndarray, occ: np.ndarray) -> None:
    for t, order in enumerate(boxes.orders):
        fixed = boxes.fixed[order, t]
        # Occupancy is a union per class, so the order of its boxes does not matter.
        for c in range(len(AGENT_CLASSES)):
            of_class = boxes.classes[order] == c
            if of_class.any():
                drawing.fill_boxes([out[_OCC_CHANNELS[c] + t], occ[c, t]], fixed[of_class], 1.0)
        attr_imgs = [
            out[ch.Z.start + t],
            out[ch.VELOCITY_X.start + t],
            out[ch.VELOCITY_Y.start + t],
            out[ch.SPEED.start + t],
        ]
        drawing.fill_boxes(attr_imgs, fixed, boxes.values[order, t])
    fixed = boxes.fixed[boxes.size_order, boxes.size_at]
    drawing.fill_boxes([out[ch.WIDTH], out[ch.HEIGHT], out[ch.LENGTH]], fixed, boxes.sizes)


def _draw_order(mask: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Indices where `mask`, farthest first; on equal distance the lower index first (so the higher one wins)."""
    idx = np.flatnonzero(mask)
    return idx[np.lexsort((idx, -dist[idx]))]


@dataclass(frozen=True)
class _MapGeometry:
    """Map elements that reach the raster, with their fixed-point vertices and drawing style."""

    elements: np.ndarray  # int64 [E'] element indices in view
    shapes: list  # int32 [n, 2] fixed-point vertices of each
    kinds: np.ndarray  # int8 [E']
    types: np.ndarray  # int16 [E']
    ids: np.ndarray  # int64 [E']
    sdc_points: np.ndarray  # float64 [P, 2] every map point in the SDC frame
    pixel_points: np.ndarray  # float64 [P, 2] every map point in pixels


def _map_geometry(scenario: Scenario, grid: GridPreset, frame: SdcFrame, margin_px: float) -> _MapGeometry:
    m = scenario.map
    pts = m.points
    if not np.isfinite(pts).all():
        raise _invalid(scenario, f"non-finite map point at index {int(np.argwhere(~np.isfinite(pts))[0, 0])}")
    x, y = world_to_sdc(frame, pts[:, 0], pts[:, 1])
    px = drawing.apply_affine(grid.sdc_frame_to_pixel(), x, y)
    counts = np.diff(m.offsets)
    nonempty = np.flatnonzero(counts > 0)
    if nonempty.size:
        starts = m.offsets[nonempty]
        lo = np.minimum.reduceat(px, starts, axis=0)
        hi = np.maximum.reduceat(px, starts, axis=0)
        size = grid.input_size
        view = (hi >= -margin_px).all(axis=1) & (lo <= size - 1 + margin_px).all(axis=1)
        elements = nonempty[view]
    else:
        elements = nonempty
    fixed = drawing.to_fixed(px)
    shapes = [fixed[m.offsets[e] : m.offsets[e + 1]] for e in elements.tolist()]
    return _MapGeometry(
        elements, shapes, m.kinds[elements], m.types[elements], m.ids[elements], np.stack([x, y], -1), px
    )


def _draw_map_elements(img: np.ndarray, geom: _MapGeometry, select: np.ndarray, thickness: int, disc_px: float) -> None:
    """Draw the in-view elements picked by boolean [E'] `select` into `img` with value 1."""
    polylines, polygons, discs = [], [], []
    for k in np.flatnonzero(select).tolist():
        kind, shape = int(geom.kinds[k]), geom.shapes[k]
        if kind == MapKind.STOP_SIGN:
            discs.append(shape)
        elif kind in POLYGON_KINDS and len(shape) >= 3:
            polygons.append(shape)
        else:
            polylines.append(shape)
    drawing.draw_polylines(img, polylines, 1.0, thickness)
    drawing.fill_polygons(img, polygons, 1.0)
    if discs:
        drawing.fill_discs(img, np.concatenate(discs), disc_px, 1.0)


def road_geometry(
    scenario: Scenario, grid: GridPreset, config: RasterConfig, frame: SdcFrame
) -> tuple[_MapGeometry, int, float]:
    """The in-view map elements, the line thickness and the stop-sign disc radius (pixels) of the road drawing."""
    ppm = grid.pixels_per_meter
    thickness = drawing.line_thickness_px(config.line_width_m, ppm)
    disc_px = config.stop_sign_radius_m * ppm
    return _map_geometry(scenario, grid, frame, margin_px=max(thickness, disc_px) + 1), thickness, disc_px


def draw_road(scenario: Scenario, geom: _MapGeometry, thickness: int, disc_px: float, road: list, groups) -> list[bool]:
    """Draw the road channels 69..95 (value 1) into `road[k]` = image of channel 69 + k, and the lanes, road edges
    and other elements into `groups[0..2]`; any 2D arrays of one dtype. Channels left undrawn (no element of
    their type or light state) are not touched.

    Returns:
        drawn: per channel 69 + k, whether it was drawn.
    """
    draw = lambda img, sel: _draw_map_elements(img, geom, sel, thickness, disc_px)  # noqa: E731
    drawn = [False] * (ch.LANE_DIR_COS - ch.ROAD_ALL)
    everything = np.ones(len(geom.elements), bool)
    draw(road[0], everything)
    drawn[0] = True
    lanes = geom.kinds == MapKind.LANE
    edges = geom.kinds == MapKind.ROAD_EDGE
    for img, sel in zip(groups, (lanes, edges, ~(lanes | edges))):
        draw(img, sel)
    for k, rtype in enumerate(ch.ROAD_TYPE_CHANNELS):
        sel = geom.types == int(rtype)
        if sel.any():
            c = ch.ROAD_TYPES.start + k - ch.ROAD_ALL
            draw(road[c], sel)
            drawn[c] = True

    lights = scenario.traffic_lights
    cur = scenario.current_time_index
    on = lights.valid[cur]
    for k, state in enumerate(ch.TRAFFIC_LIGHT_CHANNELS):
        lane_ids = lights.lane_ids[cur][on & (lights.states[cur] == int(state))]
        if lane_ids.size:
            c = ch.TRAFFIC_LIGHTS.start + k - ch.ROAD_ALL
            draw(road[c], lanes & np.isin(geom.ids, lane_ids))
            drawn[c] = True
    return drawn


@dataclass(frozen=True)
class LaneSegments:
    """Lane direction as drawn: `ids` [H, W] (uint16, or int32 beyond 65535 segments) holds segment k + 1 where
    segment k won the pixel, 0 off lanes; `cos`, `sin` float32 [K + 1] its direction (entry 0: no lane, 0.0)."""

    ids: np.ndarray
    cos: np.ndarray
    sin: np.ndarray


def lane_segments(
    scenario: Scenario, geom: _MapGeometry, thickness: int, size: int, ids: np.ndarray | None = None
) -> LaneSegments | None:
    """Draw the lane-direction segment ids (into `ids`, zeroed here, when given and of the needed dtype); None when
    no lane segment reaches the raster."""
    m = scenario.map
    lanes = geom.kinds == MapKind.LANE
    in_view_lane = np.zeros(m.num_elements, bool)
    in_view_lane[geom.elements[lanes]] = True
    # Segments p -> p+1 of every in-view lane, in map order (so the later element wins where lanes cross).
    pe = m.point_element
    starts = np.flatnonzero(in_view_lane[pe[:-1]] & (pe[:-1] == pe[1:]))
    d = geom.sdc_points[starts + 1] - geom.sdc_points[starts]
    norm = np.hypot(d[:, 0], d[:, 1])
    p0, p1 = geom.pixel_points[starts], geom.pixel_points[starts + 1]
    reach = thickness + 1
    lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
    keep = (norm > 0) & (hi >= -reach).all(1) & (lo <= size - 1 + reach).all(1)
    if not keep.any():
        return None
    # Segment k + 1, 0 = no lane; uint16 while the ids fit (half the memory traffic of int32).
    dtype = np.uint16 if np.count_nonzero(keep) < 1 << 16 else np.int32
    if ids is None or ids.dtype != dtype or ids.shape != (size, size):
        ids = np.zeros((size, size), dtype)
    else:
        ids.fill(0)
    drawing.draw_segment_ids(ids, drawing.to_fixed(p0[keep]), drawing.to_fixed(p1[keep]), thickness)
    # [K + 1] lookup tables, entry 0 for "no lane".
    cos = np.concatenate([[0.0], d[keep, 0] / norm[keep]]).astype(np.float32)
    sin = np.concatenate([[0.0], d[keep, 1] / norm[keep]]).astype(np.float32)
    return LaneSegments(ids, cos, sin)


def _draw_road(
    scenario: Scenario, grid: GridPreset, config: RasterConfig, frame: SdcFrame, out: np.ndarray, groups: np.ndarray
) -> None:
    geom, thickness, disc_px = road_geometry(scenario, grid, config, frame)
    draw_road(scenario, geom, thickness, disc_px, list(out[ch.ROAD_ALL : ch.LANE_DIR_COS]), groups)
    lane = lane_segments(scenario, geom, thickness, grid.input_size)
    if lane is None:
        return
    flat = lane.ids.reshape(-1)
    where = np.flatnonzero(flat != 0)  # (a bool scan is several times faster than one over int32)
    seg = flat[where]
    out[ch.LANE_DIR_COS].reshape(-1)[where] = lane.cos[seg]
    out[ch.LANE_DIR_SIN].reshape(-1)[where] = lane.sin[seg]


def render_input_layers(scenario: Scenario, grid: GridPreset, config: RasterConfig) -> InputLayers:
    """Draw every input raster of `scenario` on `grid` once (see the module docstring for the conventions).

    Raises:
        ScenarioValidationError: no valid SDC at the current step, too few history steps, non-finite values.
    """
    size = grid.input_size
    frame = agent_frame(scenario)
    out = np.zeros((len(ch.INPUT_2D_CHANNELS), size, size), np.float32)
    occ = np.zeros((3, NUM_HISTORY_STEPS, size, size), np.uint8)
    groups = np.zeros((3, size, size), np.uint8)
    _draw_agents(agent_boxes(scenario, grid, frame), out, occ)
    _draw_road(scenario, grid, config, frame, out, groups)
    return InputLayers(input_2d=out, agent_occupancy=occ, road_groups=groups)


def rasterize_input_2d(scenario: Scenario, grid: GridPreset, config: RasterConfig) -> np.ndarray:
    """The 98-channel input raster, float32 [98, H, W] with H = W = grid.input_size (channel order of SPEC §5)."""
    return render_input_layers(scenario, grid, config).input_2d

