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
from ..scenario.types import POLYGON_KINDS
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
        f"scenario {scenario.scenario_id}: {reason}",
        src.path if src else None,
        src.record if src else None,
        src.offset if src else None,
    )


def _history(scenario: Scenario) -> slice:
    cur = scenario.current_time_index
    if cur < NUM_HISTORY_STEPS - 1 or cur >= scenario.num_steps:
        raise _invalid(scenario, f"current_time_index {cur} leaves no {NUM_HISTORY_STEPS} history steps")
    return slice(cur - NUM_HISTORY_STEPS + 1, cur + 1)


def _draw_agents(scenario: Scenario, grid: GridPreset, frame: SdcFrame, out: np.ndarray, occ: np.ndarray) -> None:
    tr = scenario.tracks
    hist = _history(scenario)
    classes = (ObjectType.VEHICLE, ObjectType.PEDESTRIAN, ObjectType.CYCLIST)
    drawn = tr.of_type(*classes)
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
    type_rank = {int(c): k for k, c in enumerate(classes)}
    cls = np.array([type_rank[int(v)] for v in tr.object_types[rows]], dtype=np.int64)
    occ_channels = (ch.VEHICLE_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.start, ch.PED_CYCLIST_OCCUPANCY.start)

    for t in range(NUM_HISTORY_STEPS):
        order = _draw_order(in_view[:, t], dist[:, t])
        boxes = fixed[order, t]
        # Occupancy is a union per class, so the order of its boxes does not matter.
        for c in range(len(classes)):
            of_class = cls[order] == c
            if of_class.any():
                drawing.fill_boxes([out[occ_channels[c] + t], occ[c, t]], boxes[of_class], 1.0)
        attr_imgs = [out[ch.Z.start + t], out[ch.VELOCITY_X.start + t], out[ch.VELOCITY_Y.start + t], out[ch.SPEED.start + t]]
        drawing.fill_boxes(attr_imgs, boxes, values[order, t, :4])

    # Box size from the latest valid history state, drawn in that state's footprint.
    any_valid = valid.any(axis=1)
    last = NUM_HISTORY_STEPS - 1 - np.argmax(valid[:, ::-1], axis=1)
    a_idx = np.arange(len(rows))
    last_in_view = in_view[a_idx, last] & any_valid
    order = _draw_order(last_in_view, dist[a_idx, last])
    at = last[order]
    sizes = np.stack([width[order, at], height[order, at], length[order, at]], axis=-1)
    drawing.fill_boxes([out[ch.WIDTH], out[ch.HEIGHT], out[ch.LENGTH]], fixed[order, at], sizes)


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
    return _MapGeometry(elements, shapes, m.kinds[elements], m.types[elements], m.ids[elements], np.stack([x, y], -1), px)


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


def _draw_road(scenario: Scenario, grid: GridPreset, config: RasterConfig, frame: SdcFrame, out: np.ndarray, groups: np.ndarray) -> None:
    ppm = grid.pixels_per_meter
    thickness = drawing.line_thickness_px(config.line_width_m, ppm)
    disc_px = config.stop_sign_radius_m * ppm
    geom = _map_geometry(scenario, grid, frame, margin_px=max(thickness, disc_px) + 1)
    everything = np.ones(len(geom.elements), bool)
    draw = lambda img, sel: _draw_map_elements(img, geom, sel, thickness, disc_px)  # noqa: E731

    draw(out[ch.ROAD_ALL], everything)
    lanes = geom.kinds == MapKind.LANE
    edges = geom.kinds == MapKind.ROAD_EDGE
    for img, sel in zip(groups, (lanes, edges, ~(lanes | edges))):
        draw(img, sel)
    for k, rtype in enumerate(ch.ROAD_TYPE_CHANNELS):
        sel = geom.types == int(rtype)
        if sel.any():
            draw(out[ch.ROAD_TYPES.start + k], sel)

    lights = scenario.traffic_lights
    cur = scenario.current_time_index
    on = lights.valid[cur]
    for k, state in enumerate(ch.TRAFFIC_LIGHT_CHANNELS):
        lane_ids = lights.lane_ids[cur][on & (lights.states[cur] == int(state))]
        if lane_ids.size:
            draw(out[ch.TRAFFIC_LIGHTS.start + k], lanes & np.isin(geom.ids, lane_ids))

    _draw_lane_direction(scenario, geom, lanes, thickness, grid.input_size, out)


def _draw_lane_direction(scenario: Scenario, geom: _MapGeometry, lanes: np.ndarray, thickness: int, size: int, out: np.ndarray) -> None:
    m = scenario.map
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
        return
    # Segment k + 1, 0 = no lane; uint16 while the ids fit (half the memory traffic of int32).
    seg_ids = np.zeros((size, size), np.uint16 if np.count_nonzero(keep) < 1 << 16 else np.int32)
    drawing.draw_segment_ids(seg_ids, drawing.to_fixed(p0[keep]), drawing.to_fixed(p1[keep]), thickness)
    # [K + 1] lookup tables, entry 0 for "no lane".
    cos = np.concatenate([[0.0], d[keep, 0] / norm[keep]]).astype(np.float32)
    sin = np.concatenate([[0.0], d[keep, 1] / norm[keep]]).astype(np.float32)
    flat = seg_ids.reshape(-1)
    where = np.flatnonzero(flat != 0)  # (a bool scan is several times faster than one over int32)
    seg = flat[where]
    out[ch.LANE_DIR_COS].reshape(-1)[where] = cos[seg]
    out[ch.LANE_DIR_SIN].reshape(-1)[where] = sin[seg]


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
    _draw_agents(scenario, grid, frame, out, occ)
    _draw_road(scenario, grid, config, frame, out, groups)
    return InputLayers(input_2d=out, agent_occupancy=occ, road_groups=groups)


def rasterize_input_2d(scenario: Scenario, grid: GridPreset, config: RasterConfig) -> np.ndarray:
    """The 98-channel input raster, float32 [98, H, W] with H = W = grid.input_size (channel order of SPEC §5)."""
    return render_input_layers(scenario, grid, config).input_2d

