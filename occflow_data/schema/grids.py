"""Grid presets: the fixed 256x256 challenge output grid and the supersampled, padded input grids (SPEC §2).

Each preset also carries the step layout of the dataset it is for (schema/timeline.py): `paper` and `challenge`
are WOMD's, `av2-paper` and `av2` the same geometry for Argoverse 2 (6 waypoints instead of 8).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .timeline import AV2, WOMD, Timeline, timeline_from_numbers

# The challenge output grid: 80 m x 80 m at 3.2 px/m, SDC at (row 192, col 128) facing up.
OUTPUT_SIZE = 256
OUTPUT_PIXELS_PER_METER = 3.2
SDC_ROW = 192
SDC_COL = 128
# WOMD's step layout, for code that only ever reads WOMD scenes; everything else takes `grid.timeline`.
NUM_WAYPOINTS = WOMD.num_waypoints
NUM_HISTORY_STEPS = WOMD.num_history_steps  # the input steps (11 for every timeline)
CURRENT_STEP = WOMD.current_step
NUM_STEPS = WOMD.num_steps
STEPS_PER_WAYPOINT = WOMD.steps_per_waypoint
# Ground truth samples each agent box on a uniform grid of points (the challenge's OccupancyFlowTaskConfig).
AGENT_POINTS_PER_SIDE_LENGTH = 48
AGENT_POINTS_PER_SIDE_WIDTH = 16


@dataclass(frozen=True)
class GridPreset:
    """An input grid: the output grid supersampled by `supersample` and padded by `margin` output cells a side.

    Input pixel (R, C) has its centre at output-cell coordinate (R/s + (1-s)/(2s) - m, C/s + (1-s)/(2s) - m),
    so each output cell is exactly an s x s block and rows/cols [m*s, (m+256)*s) crop the output region.
    Axis order of every raster is (row, col) = (down, right); the SDC faces up (-row). `timeline` is the step
    layout of the dataset the preset is for (its waypoint count sets the ground truth's first axis).
    """

    name: str
    supersample: int
    margin: int
    timeline: Timeline = field(default=WOMD)

    @property
    def num_waypoints(self) -> int:
        """Ground-truth waypoints of a sample at this preset (the first axis of every gt_* array)."""
        return self.timeline.num_waypoints

    def same_geometry(self, other: GridPreset) -> bool:
        """Whether two presets draw the same rasters (supersample and margin), whatever their timelines."""
        return (self.supersample, self.margin) == (other.supersample, other.margin)

    @property
    def input_size(self) -> int:
        """Input raster height == width in pixels."""
        return (OUTPUT_SIZE + 2 * self.margin) * self.supersample

    @property
    def pixels_per_meter(self) -> float:
        """Input raster resolution."""
        return OUTPUT_PIXELS_PER_METER * self.supersample

    @property
    def meters_per_pixel(self) -> float:
        return 1.0 / self.pixels_per_meter

    @property
    def extent_m(self) -> float:
        """Side length of the input raster in metres."""
        return self.input_size / self.pixels_per_meter

    @property
    def crop(self) -> tuple[int, int]:
        """Input rows/cols [start, stop) that cover the output grid exactly."""
        start = self.margin * self.supersample
        return start, start + OUTPUT_SIZE * self.supersample

    def crop_to_output(self, x):
        """The part of an input-grid array [..., input_size, input_size] inside the output region (numpy or torch)."""
        self._check_input(x)
        a, b = self.crop
        return x[..., a:b, a:b]

    def pool_to_output(self, x, reduce: str = "max"):
        """An input-grid array [..., input_size, input_size] on the 256 x 256 output grid: the crop, then the max (or
        "mean") over each supersample x supersample block, which is exactly one output cell (numpy or torch)."""
        if reduce not in ("max", "mean"):
            raise ValueError(f"reduce must be 'max' or 'mean', got {reduce!r}")
        y = self.crop_to_output(x)
        s = self.supersample
        if s == 1:
            return y
        y = y.reshape(tuple(y.shape[:-2]) + (OUTPUT_SIZE, s, OUTPUT_SIZE, s))
        if hasattr(y, "amax"):  # a torch tensor (occflow_data never imports torch)
            return y.amax(dim=(-3, -1)) if reduce == "max" else y.mean(dim=(-3, -1))
        return y.max(axis=(-3, -1)) if reduce == "max" else y.mean(axis=(-3, -1))

    def _check_input(self, x) -> None:
        if tuple(x.shape[-2:]) != (self.input_size, self.input_size):
            raise ValueError(f"grid {self.name!r} takes [..., {self.input_size}, {self.input_size}] arrays, "
                             f"got shape {tuple(x.shape)}")

    def sdc_frame_to_pixel(self) -> np.ndarray:
        """2x3 affine mapping SDC-frame metres (x', y') to continuous input pixel (col, row), centres at integers."""
        s, m, ppm = self.supersample, self.margin, OUTPUT_PIXELS_PER_METER
        off = (s - 1) / 2.0
        return np.array(
            [[s * ppm, 0.0, s * (SDC_COL + m) + off], [0.0, -s * ppm, s * (SDC_ROW + m) + off]], dtype=np.float64
        )

    def pixel_centers_m(self) -> tuple[np.ndarray, np.ndarray]:
        """SDC-frame x' of each input column centre and y' of each input row centre, in metres."""
        s, m = self.supersample, self.margin
        idx = np.arange(self.input_size, dtype=np.float64)
        cell = idx / s + (1 - s) / (2 * s) - m
        x = (cell - SDC_COL) / OUTPUT_PIXELS_PER_METER
        y = -(cell - SDC_ROW) / OUTPUT_PIXELS_PER_METER
        return x, y

    def to_metadata(self) -> dict:
        """All numbers of the preset, for a dataset's metadata document."""
        d = {"name": self.name, "supersample": self.supersample, "margin": self.margin}
        d.update(
            input_size=self.input_size,
            pixels_per_meter=self.pixels_per_meter,
            meters_per_pixel=self.meters_per_pixel,
            extent_m=self.extent_m,
            crop=list(self.crop),
            sdc_frame_to_pixel=self.sdc_frame_to_pixel().tolist(),
            output_size=OUTPUT_SIZE,
            output_pixels_per_meter=OUTPUT_PIXELS_PER_METER,
            output_sdc_row=SDC_ROW,
            output_sdc_col=SDC_COL,
            num_waypoints=self.timeline.num_waypoints,
            num_history_steps=self.timeline.num_history_steps,
        )
        return d


PAPER = GridPreset(name="paper", supersample=2, margin=64)
CHALLENGE = GridPreset(name="challenge", supersample=1, margin=0)
AV2_PAPER = GridPreset(name="av2-paper", supersample=2, margin=64, timeline=AV2)
AV2_CHALLENGE = GridPreset(name="av2", supersample=1, margin=0, timeline=AV2)
GRID_PRESETS: dict[str, GridPreset] = {g.name: g for g in (PAPER, CHALLENGE, AV2_PAPER, AV2_CHALLENGE)}


def grids_for_timeline(timeline: Timeline) -> list[str]:
    """Names of the presets for a dataset's timeline, e.g. ['av2-paper', 'av2'] for Argoverse 2."""
    return [name for name, g in GRID_PRESETS.items() if g.timeline == timeline]


def get_grid(name: str) -> GridPreset:
    """Look up a grid preset by name."""
    try:
        return GRID_PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown grid preset {name!r}; choose one of {sorted(GRID_PRESETS)}") from None


def grid_from_metadata(meta: Mapping) -> GridPreset:
    """The grid preset a dataset's metadata document records (its `grid` section, and for a preset this code does
    not know, the timeline its waypoint numbers name).

    Raises:
        ValueError: the grid section lacks name / supersample / margin, or names waypoints no timeline has.
    """
    g = meta.get("grid")
    if isinstance(g, str):
        return get_grid(g)
    if not isinstance(g, Mapping) or not {"name", "supersample", "margin"} <= set(g):
        raise ValueError(f"metadata grid {str(g)[:200]!r} lacks name/supersample/margin")
    supersample, margin, count = g["supersample"], g["margin"], g.get("num_waypoints")
    if type(supersample) is not int or type(margin) is not int or not (1 <= supersample <= 64 and 0 <= margin <= 4096):
        raise ValueError(f"metadata grid supersample {str(supersample)[:20]!r} and margin {str(margin)[:20]!r} are not "
                         "a grid's")
    if count is not None and (type(count) is not int or not 1 <= count <= 1000):
        raise ValueError(f"metadata grid num_waypoints {str(count)[:20]!r} is not a waypoint count")
    name = str(g["name"])
    known = GRID_PRESETS.get(name)
    if known is not None:  # a dataset's numbers are its preset's (hostile metadata: checked)
        if (known.supersample, known.margin) != (supersample, margin):
            raise ValueError(f"metadata grid {name!r} has supersample {supersample} and margin {margin}, the preset "
                             f"has {known.supersample} and {known.margin}")
        if count not in (None, known.num_waypoints):
            raise ValueError(f"metadata grid {name!r} has {count} waypoints, the preset has {known.num_waypoints}")
        return known
    timeline = WOMD
    if count is not None and count != WOMD.num_waypoints:
        waypoints = ((meta.get("ground_truth") or {}).get("waypoints") or {}) if isinstance(meta, Mapping) else {}
        try:
            timeline = timeline_from_numbers(count, int(waypoints.get("current_step", -1)), waypoints.get("step"),
                                             int(waypoints.get("steps_per_second", WOMD.steps_per_second)))
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"metadata grid {name!r}: its waypoints {str(waypoints)[:200]} are no timeline's ({e})") \
                from None
    return GridPreset(name=name, supersample=supersample, margin=margin, timeline=timeline)
