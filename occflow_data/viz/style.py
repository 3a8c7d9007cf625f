"""Colours and colour maps of every picture, defined once (light background, print-friendly, colour-blind safe).

Meaning never shares a hue: observed occupancy is blue, occluded vermillion (Okabe-Ito), speed and flow magnitude a
yellow-green ramp (no blue, no red), the history a grey ramp (light = 1 s ago, dark = now), the road light grey.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from PIL import ImageFont


def hex_rgb(h: str) -> tuple[float, float, float]:
    """'#rrggbb' -> RGB floats in [0, 1]."""
    h = h.lstrip("#")
    return tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))


BACKGROUND = hex_rgb("#ffffff")
TEXT = hex_rgb("#1a1a1a")
FAINT_TEXT = hex_rgb("#666666")
PANEL_EDGE = hex_rgb("#b0b0b0")
ROAD = hex_rgb("#d6d6d6")
ROAD_EDGE = hex_rgb("#a3a3a3")
OBSERVED = hex_rgb("#0072b2")  # Okabe-Ito blue
OCCLUDED = hex_rgb("#d55e00")  # Okabe-Ito vermillion
OBSERVED_LINE = hex_rgb("#003d66")
OCCLUDED_LINE = hex_rgb("#8a3c00")
FOOTPRINT_LINE = hex_rgb("#4d4d4d")
ARROW = hex_rgb("#111111")
CROP_LINE = hex_rgb("#333333")
SDC_FILL = hex_rgb("#ffffff")
SDC_LINE = hex_rgb("#000000")
HISTORY_OLDEST = hex_rgb("#d0d0d0")
HISTORY_NOW = hex_rgb("#3a3a3a")

# Colour maps as anchor tables (position in [0, 1], colour), interpolated linearly.
COLORMAPS: dict[str, tuple[tuple[float, str], ...]] = {
    # speed and flow magnitude: light yellow-green (slow) to dark green (fast)
    "speed": ((0.0, "#e5f5a0"), (0.25, "#addd8e"), (0.5, "#78c679"), (0.75, "#31a354"), (1.0, "#005a32")),
    # signed values (velocity components, z): purple (-) through light grey (0) to green (+)
    "signed": ((0.0, "#40004b"), (0.2, "#9970ab"), (0.42, "#e7d4e8"), (0.5, "#f0f0f0"), (0.58, "#d9f0d3"),
               (0.8, "#5aae61"), (1.0, "#00441b")),
    # box sizes: light to dark brown
    "size": ((0.0, "#fee6ce"), (0.5, "#fd8d3c"), (1.0, "#7f2704")),
    # the history ramp, oldest to now
    "history": ((0.0, "#d0d0d0"), (1.0, "#3a3a3a")),
}


@cache
def colormap_lut(name: str, n: int = 256) -> np.ndarray:
    """float32 [n, 3] table of colour map `name`."""
    anchors = COLORMAPS[name]
    pos = np.array([a[0] for a in anchors])
    cols = np.array([hex_rgb(a[1]) for a in anchors])
    x = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(x, pos, cols[:, c]) for c in range(3)], -1).astype(np.float32)


def apply_colormap(values: np.ndarray, name: str, vmin: float, vmax: float) -> np.ndarray:
    """float RGB [..., 3] of `values` on colour map `name` between vmin and vmax (clipped)."""
    lut = colormap_lut(name)
    span = (vmax - vmin) or 1.0
    idx = np.clip((np.nan_to_num(values, nan=vmin) - vmin) / span, 0.0, 1.0) * (len(lut) - 1)
    return lut[np.rint(idx).astype(np.int32)]


# Road types of the 2D input, grouped into legend entries (channel name suffixes after "road_").
ROAD_TYPE_GROUPS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("lane centre", "#b8b8b8", ("lane_freeway", "lane_surface_street")),
    ("bike lane", "#6baed6", ("lane_bike_lane",)),
    ("white line", "#7a7a7a", ("road_line_broken_single_white", "road_line_solid_single_white",
                                "road_line_solid_double_white")),
    ("yellow line", "#e6ab02", ("road_line_broken_single_yellow", "road_line_broken_double_yellow",
                                 "road_line_solid_single_yellow", "road_line_solid_double_yellow",
                                 "road_line_passing_double_yellow")),
    ("road edge", "#1f1f1f", ("road_edge_boundary", "road_edge_median")),
    ("crosswalk", "#984ea3", ("crosswalk",)),
    ("speed bump", "#ff7f00", ("speed_bump",)),
    ("driveway", "#a65628", ("driveway",)),
    ("stop sign", "#e41a1c", ("stop_sign",)),
)

# Traffic-light states (channel name suffixes after "traffic_light_"), grouped.
TRAFFIC_LIGHT_GROUPS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("unknown", "#8c8c8c", ("unknown",)),
    ("stop", "#e41a1c", ("arrow_stop", "stop", "flashing_stop")),
    ("caution", "#f2b600", ("arrow_caution", "caution", "flashing_caution")),
    ("go", "#33a02c", ("arrow_go", "go")),
)

# The 3D input's road features.
VOXEL_ROAD_COLOURS: tuple[tuple[str, str], ...] = (
    ("road centre", "#b8b8b8"), ("road edge", "#1f1f1f"), ("other road", "#e6ab02"))


@cache
def font(size: int = 13) -> ImageFont.ImageFont:
    """Pillow's built-in scalable font at `size` px (no system font needed)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()
