"""The sample sheet: the chosen panels of one sample (inputs, 3D input, ground truth), rows wrapped to a width."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from PIL import Image

from .figure import GAP, Panel, compose, save_png
from .panels import PANELS, channel_panels
from .scene import Scene

DEFAULT_PANELS: tuple[str, ...] = (
    "vehicles", "pedestrians_cyclists", "speed", "velocity_x", "velocity_y", "z", "box_length", "road",
    "traffic_lights", "lane_direction", "input_3d", "gt_occupancy", "gt_flow",
)
MAX_WIDTH = 2200


def check_panels(names: Sequence[str]) -> list[str]:
    """`names` if all are panel names; ValueError naming the unknown ones and the choices otherwise."""
    unknown = [n for n in names if n not in PANELS]
    if unknown:
        raise ValueError(f"unknown panels {unknown}; choose from {', '.join(PANELS)}")
    return list(names)


def _wrap(panels: list[Panel], max_width: int) -> list[list[Panel]]:
    rows: list[list[Panel]] = [[]]
    width = 0
    for p in panels:
        if rows[-1] and width + GAP + p.width > max_width:
            rows.append([])
            width = 0
        width += (GAP if rows[-1] else 0) + p.width
        rows[-1].append(p)
    return rows


def header(scene: Scene) -> str:
    """The figure's first line: scenario and grid."""
    g = scene.grid
    grid = (f"{g.name} grid: input {g.extent_m:g} m at {g.pixels_per_meter:g} px/m, dashed square = 80 m output grid"
            if g is not None else "output grid 80 m")
    return f"scenario {scene.scenario_id}  |  {grid}  |  SDC heading up"


def render_sample(sample: Mapping | Scene, panels: Sequence[str] | None = None, scale: float = 1.0,
                  max_width: int = MAX_WIDTH) -> Image.Image:
    """The sheet of one sample: each of `panels` (default DEFAULT_PANELS; see `PANELS`) that the sample has data
    for, every panel at `scale` image pixels per output cell (1 m = 3.2 * scale px), rows at most `max_width` px.

    Input panels go in rows first, then the 3D input, then one row per ground-truth panel (a panel per waypoint).
    """
    scene = sample if isinstance(sample, Scene) else Scene.from_sample(sample)
    names = check_panels(list(panels) if panels is not None else list(DEFAULT_PANELS))
    inputs: list[Panel] = []
    rows: list[list[Panel]] = []
    for name in names:
        spec = PANELS[name]
        if spec.kind == "truth":
            drawn = spec.draw(scene, scale)
            rows += _wrap(drawn, max_width) if drawn else []
        elif scene.has_input:
            inputs += spec.draw(scene, scale)
    return compose(_wrap(inputs, max_width) + rows if inputs else rows, header=header(scene))


def save_sample_sheet(sample: Mapping | Scene, out: str | Path, **kwargs) -> Path:
    """Write `render_sample(sample, **kwargs)` as a PNG to `out`; returns `out`."""
    return save_png(render_sample(sample, **kwargs), out)


def check_groups(names: Sequence[str]) -> list[str]:
    """`names` if all are input_2d channel groups; ValueError naming the unknown ones and the choices otherwise."""
    from ..schema.channels import CHANNEL_GROUPS

    unknown = [g for g in names if g not in CHANNEL_GROUPS]
    if unknown:
        raise ValueError(f"unknown channel groups {unknown}; choose from {', '.join(CHANNEL_GROUPS)}")
    return list(names)


def render_channels(sample: Mapping | Scene, groups: Sequence[str], scale: float = 1.0,
                    max_width: int = MAX_WIDTH) -> Image.Image:
    """Every channel of each input_2d group in `groups` (names of schema.channels.CHANNEL_GROUPS), a panel each."""
    check_groups(groups)
    scene = sample if isinstance(sample, Scene) else Scene.from_sample(sample)
    rows: list[list[Panel]] = []
    for g in groups:
        rows += _wrap(channel_panels(scene, g, scale), max_width)
    return compose(rows, header=header(scene))
