"""The panels of a sample: one function per picture of the inputs or the ground truth, registered by name.

An input panel shows the whole input grid (at the paper preset 120 m, with the 80 m output region dashed), a
ground-truth panel the output grid; both at the same metres per pixel. Every panel marks the SDC and has a scale bar.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from ..schema import channels as ch
from ..schema.grids import OUTPUT_PIXELS_PER_METER
from . import layers, legends, marks, style
from .figure import Panel
from .frame import Frame, fit
from .scene import Scene

MPS_PER_CELL = OUTPUT_PIXELS_PER_METER ** -1  # 1 cell of flow over 1 s = 0.3125 m/s


@dataclass(frozen=True)
class PanelSpec:
    """A named panel (or row of panels, one per waypoint) of the sample sheet."""

    name: str
    kind: str  # "input", "input_3d" or "truth"
    what: str
    draw: Callable[[Scene, float], list[Panel]]


PANELS: dict[str, PanelSpec] = {}


def _register(name: str, kind: str, what: str):
    def deco(fn):
        PANELS[name] = PanelSpec(name, kind, what, fn)
        return fn
    return deco


def finish(img: np.ndarray, frame: Frame, sdc: bool = True) -> np.ndarray:
    """uint8 image of a float layer stack, with the output crop (input views), SDC marker and scale bar."""
    out = layers.to_uint8(img)
    marks.crop(out, frame)
    if sdc:
        marks.sdc(out, frame)
    marks.scale_bar(out, frame)
    return out


def road_base(scene: Scene, frame: Frame, region: str) -> np.ndarray:
    """The background and road of a view (made once per scene, region and size)."""
    key = ("road_base", region, frame.size)
    if key not in scene._cache:
        road_all, road_edge = scene.road(region)
        fitted = [None if m is None else fit(m, frame.size, masks=True) for m in (road_all, road_edge)]
        scene._cache[key] = layers.road(layers.blank(frame.size), *fitted)
    return scene._cache[key].copy()


def _input_frame(scene: Scene, scale: float) -> Frame:
    return Frame.input(scene.grid, scale)


def _history_panel(scene: Scene, scale: float, sl: slice, title: str) -> list[Panel]:
    frame = _input_frame(scene, scale)
    img = road_base(scene, frame, "input")
    stack = np.stack([scene.plane(c) for c in range(sl.start, sl.stop)])
    last = fit(layers.last_step(stack), frame.size, masks=True)
    img = layers.history(img, last, stack.shape[0])
    return [Panel(title, finish(img, frame), [legends.history_bar(frame.size)])]


@_register("vehicles", "input", "vehicle boxes at the 11 history steps (channels 0-10)")
def vehicles(scene: Scene, scale: float) -> list[Panel]:
    return _history_panel(scene, scale, ch.VEHICLE_OCCUPANCY, "vehicles, t = -1 s .. now")


@_register("pedestrians_cyclists", "input", "pedestrian and cyclist boxes at the history steps (channels 11-21)")
def pedestrians_cyclists(scene: Scene, scale: float) -> list[Panel]:
    return _history_panel(scene, scale, ch.PED_CYCLIST_OCCUPANCY, "pedestrians + cyclists, t = -1 s .. now")


def _attribute_panel(scene: Scene, scale: float, c: int, title: str, cmap: str, label: str,
                     signed: bool, floor: float) -> list[Panel]:
    frame = _input_frame(scene, scale)
    img = road_base(scene, frame, "input")
    v = scene.plane(c)
    where = scene.footprints("input")
    top = float(np.abs(v[where]).max()) if where.any() else 0.0
    vmax = legends.nice_max(top, floor)
    vmin = -vmax if signed else 0.0
    if v.shape[0] > frame.size and v.shape[0] % frame.size == 0:
        f = v.shape[0] // frame.size  # keep each output pixel's largest-magnitude value (thin agents stay visible)
        blocks = v.reshape(frame.size, f, frame.size, f).transpose(0, 2, 1, 3).reshape(frame.size, frame.size, -1)
        pick = np.abs(blocks).argmax(axis=-1)
        v_fit = np.take_along_axis(blocks, pick[..., None], -1)[..., 0]
    else:
        v_fit = fit(v, frame.size)
    mask = fit(where, frame.size, masks=True)
    img = layers.values(img, v_fit, mask, cmap, vmin, vmax)
    out = layers.to_uint8(img)
    marks.outline(out, mask, style.FOOTPRINT_LINE)
    marks.crop(out, frame)
    marks.sdc(out, frame)
    marks.scale_bar(out, frame)
    return [Panel(title, out, [legends.colour_bar(frame.size, cmap, vmin, vmax, label)])]


T_NOW = ch.HISTORY[-1]


@_register("speed", "input", "speed at the current step (channel 65), m/s")
def speed(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.SPEED.start + T_NOW, "speed, now", "speed", "speed, m/s", False, 5.0)


@_register("velocity_x", "input", "velocity x' (right) at the current step (channel 43), m/s")
def velocity_x(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.VELOCITY_X.start + T_NOW, "velocity x' (right), now", "signed",
                            "v_x', m/s (+ = right)", True, 2.0)


@_register("velocity_y", "input", "velocity y' (ahead) at the current step (channel 54), m/s")
def velocity_y(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.VELOCITY_Y.start + T_NOW, "velocity y' (ahead), now", "signed",
                            "v_y', m/s (+ = SDC heading)", True, 2.0)


@_register("z", "input", "box centre height relative to the SDC at the current step (channel 32), m")
def z(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.Z.start + T_NOW, "z - z(SDC), now", "signed", "height, m", True, 1.0)


@_register("box_length", "input", "box length (channel 68), m")
def box_length(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.LENGTH, "box length", "size", "length, m", False, 5.0)


@_register("box_width", "input", "box width (channel 66), m")
def box_width(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.WIDTH, "box width", "size", "width, m", False, 2.0)


@_register("box_height", "input", "box height (channel 67), m")
def box_height(scene: Scene, scale: float) -> list[Panel]:
    return _attribute_panel(scene, scale, ch.HEIGHT, "box height", "size", "height, m", False, 2.0)


def _categories(scene: Scene, frame: Frame, groups, prefix: str, thick: bool = False) -> tuple[np.ndarray, list]:
    img = layers.blank(frame.size)
    entries = []
    for label, colour, names in groups:
        idx = [ch.INPUT_2D_CHANNELS.index(prefix + n) for n in names]
        m = np.logical_or.reduce([scene.plane(c) != 0 for c in idx])
        if not m.any():
            continue
        mf = fit(m, frame.size, masks=True)
        if thick:
            mf = cv2.dilate(mf.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        img = layers.paint(img, mf, style.hex_rgb(colour))
        entries.append((label, style.hex_rgb(colour), "line"))
    return img, entries


@_register("road", "input", "the 17 roadgraph types (channels 70-86), grouped")
def road(scene: Scene, scale: float) -> list[Panel]:
    frame = _input_frame(scene, scale)
    img, entries = _categories(scene, frame, style.ROAD_TYPE_GROUPS, "road_")
    legend = legends.swatches(frame.size, entries or [("no road", style.ROAD, "line")])
    return [Panel("road graph", finish(img, frame), [legend])]


@_register("traffic_lights", "input", "traffic-light states on their lanes at the current step (channels 87-95)")
def traffic_lights(scene: Scene, scale: float) -> list[Panel]:
    frame = _input_frame(scene, scale)
    base = road_base(scene, frame, "input")
    img, entries = _categories(scene, frame, style.TRAFFIC_LIGHT_GROUPS, "traffic_light_", thick=True)
    lit = np.any(img != np.asarray(style.BACKGROUND, np.float32), axis=-1)
    img = np.where(lit[..., None], img, base)
    return [Panel("traffic lights, now", finish(img, frame),
                  [legends.swatches(frame.size, entries or [("no lights", style.ROAD, "line")])])]


@_register("lane_direction", "input", "lane directions on lane centres (channels 96-97), as arrows")
def lane_direction(scene: Scene, scale: float) -> list[Panel]:
    frame = _input_frame(scene, scale)
    img = road_base(scene, frame, "input")
    cos, sin = scene.plane(ch.LANE_DIR_COS), scene.plane(ch.LANE_DIR_SIN)
    lanes = (cos != 0) | (sin != 0)
    lanes_f = fit(lanes, frame.size, masks=True)
    img = layers.paint(img, lanes_f, style.hex_rgb("#9a9a9a"))
    out = layers.to_uint8(img)
    marks.direction_arrows(out, frame, fit(cos, frame.size), fit(sin, frame.size), lanes_f,
                           spacing_px=max(10, int(round(4 * frame.pixels_per_meter))))
    marks.crop(out, frame)
    marks.sdc(out, frame)
    marks.scale_bar(out, frame)
    return [Panel("lane direction", out, [legends.swatches(frame.size, [("lane heading", style.ARROW, "arrow")])])]


@_register("input_3d", "input_3d", "the sparse 3D input: agent voxels over time and the 3 road features")
def input_3d(scene: Scene, scale: float) -> list[Panel]:
    if scene.voxels is None or scene.grid is None:
        return []
    coords, feats = scene.voxels
    frame = _input_frame(scene, scale)
    n = scene.grid.input_size
    t_n = ch.INPUT_3D_TIME_STEPS
    agents = np.zeros((t_n, n, n), bool)
    sel = feats[:, :3].any(axis=1)
    agents[coords[sel, 0], coords[sel, 1], coords[sel, 2]] = True
    img = layers.blank(frame.size)
    entries = []
    for j, (label, colour) in enumerate(style.VOXEL_ROAD_COLOURS):
        m = np.zeros((n, n), bool)
        s = feats[:, 3 + j] != 0
        m[coords[s, 1], coords[s, 2]] = True
        if m.any():
            img = layers.paint(img, fit(m, frame.size, masks=True), style.hex_rgb(colour))
            entries.append((label, style.hex_rgb(colour), "line"))
    img = layers.history(img, fit(layers.last_step(agents), frame.size, masks=True), t_n)
    return [Panel(f"3D input: {len(coords)} voxels", finish(img, frame),
                  [legends.history_bar(frame.size), legends.swatches(frame.size, entries)])]


def truth_flow_max(truth: dict | None) -> float:
    """The colour-bar end (m/s) for the flows of one scenario: its fastest ground-truth flow, rounded up."""
    if not truth or "flow" not in truth:
        return 10.0
    f = np.asarray(truth["flow"])
    return legends.nice_max(float(np.hypot(f[..., 0], f[..., 1]).max()) * MPS_PER_CELL, 5.0)


def occupancy_image(scene: Scene, frame: Frame, observed, occluded) -> np.ndarray:
    """uint8: road, then observed (blue) and occluded (vermillion) occupancy of one waypoint, SDC, scale bar."""
    img = road_base(scene, frame, "output")
    img = layers.occupancy(img, None if observed is None else fit(np.asarray(observed, np.float32), frame.size),
                           None if occluded is None else fit(np.asarray(occluded, np.float32), frame.size))
    return finish(img, frame)


def flow_image(scene: Scene, frame: Frame, flow: np.ndarray, weight: np.ndarray, vmax: float) -> np.ndarray:
    """uint8: road, the flow's speed (m/s) where `weight` (occupancy) is, and motion arrows, SDC, scale bar."""
    img = road_base(scene, frame, "output")
    mps = np.hypot(flow[..., 0], flow[..., 1]) * MPS_PER_CELL
    img = layers.values(img, fit(mps.astype(np.float32), frame.size), fit(np.asarray(weight, np.float32), frame.size),
                        "speed", 0.0, vmax)
    out = layers.to_uint8(img)
    marks.flow_arrows(out, frame, flow, weight)
    marks.sdc(out, frame)
    marks.scale_bar(out, frame)
    return out


def occupancy_legend(width: int, predicted: bool = False) -> np.ndarray:
    kind = "fill"
    return legends.swatches(width, [("observed", style.OBSERVED, kind), ("occluded", style.OCCLUDED, kind),
                                    ("SDC", style.SDC_LINE, "sdc")]
                            + ([("opacity = probability", style.FAINT_TEXT, "outline")] if predicted else []))


def flow_legend(width: int, vmax: float) -> list[np.ndarray]:
    return [legends.colour_bar(width, "speed", 0.0, vmax, "|flow| over 1 s, m/s (1 cell = 0.3125 m)"),
            legends.swatches(width, [("motion in the last second (-flow)", style.ARROW, "arrow")])]


@_register("gt_occupancy", "truth", "ground-truth occupancy at every waypoint, observed and occluded")
def gt_occupancy(scene: Scene, scale: float) -> list[Panel]:
    if not scene.truth:
        return []
    frame = Frame.output(scale)
    t = scene.truth
    count = len(t["observed_occupancy"])
    occluded = t.get("occluded_occupancy", [None] * count)
    panels = [Panel(f"truth occupancy, t + {k + 1} s",
                    occupancy_image(scene, frame, t["observed_occupancy"][k], occluded[k]))
              for k in range(count)]
    panels[0].legends.append(occupancy_legend(frame.size))
    return panels


@_register("gt_flow", "truth", "ground-truth backward flow at every waypoint: speed colour and motion arrows")
def gt_flow(scene: Scene, scale: float) -> list[Panel]:
    if not scene.truth or "flow" not in scene.truth:
        return []
    frame = Frame.output(scale)
    t = scene.truth
    vmax = truth_flow_max(t)
    weight = np.clip(t["observed_occupancy"] + t.get("occluded_occupancy", 0), 0, 1)
    panels = [Panel(f"truth flow, t + {k + 1} s", flow_image(scene, frame, t["flow"][k], weight[k], vmax))
              for k in range(len(t["flow"]))]
    panels[0].legends += flow_legend(frame.size, vmax)
    return panels


@_register("gt_flow_origin", "truth", "ground-truth flow-origin occupancy (all agents 1 s before each waypoint)")
def gt_flow_origin(scene: Scene, scale: float) -> list[Panel]:
    if not scene.truth or "flow_origin_occupancy" not in scene.truth:
        return []
    frame = Frame.output(scale)
    o = scene.truth["flow_origin_occupancy"]
    panels = []
    for k in range(len(o)):
        img = layers.paint(road_base(scene, frame, "output"), fit(np.asarray(o[k], np.float32), frame.size),
                           style.HISTORY_NOW)
        panels.append(Panel(f"flow origin, t + {k} s", finish(img, frame)))
    return panels


_TIMED = {"z": ("signed", "z - z(SDC), m", 1.0), "velocity_x": ("signed", "v_x', m/s", 2.0),
          "velocity_y": ("signed", "v_y', m/s", 2.0), "speed": ("speed", "speed, m/s", 5.0)}


def channel_panels(scene: Scene, group: str, scale: float) -> list[Panel]:
    """Every channel of one input_2d group (schema.channels.CHANNEL_GROUPS) as its own panel: masks dark on the
    road, values on their colour map over the agents present at that channel's step, one colour bar per group."""
    if not scene.has_input:
        return []
    sl = ch.CHANNEL_GROUPS[group]
    frame = _input_frame(scene, scale)
    chans = list(range(sl.start, sl.stop))
    planes = [scene.plane(c) for c in chans]
    panels = []
    if group in _TIMED or group in ("box_size", "lane_direction"):
        cmap, label, floor = _TIMED.get(group, ("size", "box size, m", 2.0) if group == "box_size" else
                                        ("signed", "lane direction (cos, sin)", 1.0))
        signed = cmap == "signed"
        top = max(float(np.abs(p).max()) for p in planes)
        vmax = 1.0 if group == "lane_direction" else legends.nice_max(top, floor)
        vmin = -vmax if signed else 0.0
        for c, p in zip(chans, planes):
            if group in _TIMED:
                t = c - sl.start
                where = ((scene.plane(ch.VEHICLE_OCCUPANCY.start + t) != 0)
                         | (scene.plane(ch.PED_CYCLIST_OCCUPANCY.start + t) != 0))
            else:
                where = (planes[0] != 0) | (planes[-1] != 0) if group == "lane_direction" else scene.footprints()
            mask = fit(where, frame.size, masks=True)
            img = layers.values(road_base(scene, frame, "input"), fit(p, frame.size), mask, cmap, vmin, vmax)
            panels.append(Panel(f"{c}: {ch.INPUT_2D_CHANNELS[c]}", finish(img, frame)))
        panels[0].legends.append(legends.colour_bar(frame.size, cmap, vmin, vmax, label))
    else:
        for c, p in zip(chans, planes):
            img = layers.paint(road_base(scene, frame, "input"), fit(p != 0, frame.size, masks=True), style.HISTORY_NOW)
            panels.append(Panel(f"{c}: {ch.INPUT_2D_CHANNELS[c]}", finish(img, frame)))
    return panels
