"""Tiny hand-built scenes for ground-truth tests, placed in output-grid pixels so every expected cell is known.

The SDC (track row 0, type OTHER so it is not rendered) stands at the world origin facing world +y, which makes the
SDC frame the world frame exactly (rotation angle float32(pi/2) - float32(pi/2) = 0). A box is given by its
centre cell (row, col) at each step; positions are multiples of 1/3.2 m, exact in binary.

With yaw 0 a box of length 10 px and width 4 px (3.125 m x 1.25 m) samples its 48 x 16 points at offsets
10 i/47 - 5 px along columns and 4 j/15 - 2 px along rows: none is within 0.01 px of a rounding tie, so it covers
exactly columns col-5..col+5 and rows row-2..row+2.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from occflow_data.scenario import MapElements, ObjectType, Scenario, TrafficLights, Tracks

NUM_STEPS = 91
CURRENT = 10
PPM = 3.2
SDC_ROW, SDC_COL = 192, 128
LENGTH_PX, WIDTH_PX = 10, 4
HALF_LENGTH_PX, HALF_WIDTH_PX = 5, 2


def metres(px: float | np.ndarray) -> float | np.ndarray:
    """A distance in output pixels as metres: px / 3.2 = px * 0.3125, exact in binary for integer-ish px."""
    return np.asarray(px, np.float64) * 0.3125


@dataclass
class Box:
    """One agent: its centre cell at every step ([91] arrays or scalars), yaw in the SDC frame, size in pixels."""

    row: float | np.ndarray
    col: float | np.ndarray
    yaw: float = 0.0
    length_px: float = LENGTH_PX
    width_px: float = WIDTH_PX
    object_type: ObjectType = ObjectType.VEHICLE
    valid: bool | np.ndarray = True


def moving(start: float, per_waypoint: float, at_step: int = CURRENT) -> np.ndarray:
    """[91] centre coordinate that is `start` at step `at_step` and moves `per_waypoint` px every 10 steps."""
    return start + (np.arange(NUM_STEPS) - at_step) * (per_waypoint / 10.0)


def valid_steps(steps) -> np.ndarray:
    """[91] bool valid exactly at `steps`."""
    v = np.zeros(NUM_STEPS, np.bool_)
    v[list(steps)] = True
    return v


def _per_step(v, dtype) -> np.ndarray:
    return np.broadcast_to(np.asarray(v, dtype), (NUM_STEPS,)).copy()


def gt_scene(boxes: list[Box], sdc_yaw: float = np.pi / 2, sdc_type: ObjectType = ObjectType.OTHER) -> Scenario:
    """A scene of the SDC (row 0, at the origin, 10 x 4 px, facing `sdc_yaw`) plus `boxes`, 91 steps, current 10.

    Box cells are given in the SDC frame of a +y-facing SDC: world x = (col - 128) / 3.2, y = (192 - row) / 3.2.
    """
    sdc = Box(row=SDC_ROW, col=SDC_COL, yaw=sdc_yaw, object_type=sdc_type)
    agents = [sdc, *boxes]
    col = np.stack([_per_step(b.col, np.float64) for b in agents])
    row = np.stack([_per_step(b.row, np.float64) for b in agents])
    size = lambda name: np.stack([_per_step(metres(getattr(b, name)), np.float32) for b in agents])  # noqa: E731
    zeros = np.zeros((len(agents), NUM_STEPS), np.float32)
    tracks = Tracks(
        ids=np.arange(1, len(agents) + 1, dtype=np.int64),
        object_types=np.array([int(b.object_type) for b in agents], np.int8),
        x=metres(col - SDC_COL),
        y=metres(SDC_ROW - row),
        z=np.zeros((len(agents), NUM_STEPS), np.float64),
        length=size("length_px"),
        width=size("width_px"),
        height=np.full_like(zeros, 1.5),
        heading=np.stack([_per_step(b.yaw, np.float32) for b in agents]),
        velocity_x=zeros,
        velocity_y=zeros.copy(),
        valid=np.stack([_per_step(b.valid, np.bool_) for b in agents]),
    )
    s = Scenario(
        scenario_id="gt-builder",
        timestamps=np.arange(NUM_STEPS, dtype=np.float64) * 0.1,
        current_time_index=CURRENT,
        sdc_index=0,
        tracks=tracks,
        tracks_to_predict=np.zeros(0, np.int64),
        difficulty=np.zeros(0, np.int8),
        objects_of_interest=np.zeros(0, np.int64),
        map=MapElements.empty(),
        traffic_lights=TrafficLights.empty(NUM_STEPS),
    )
    s.validate()
    return s


def rect(row: int, col: int, half_rows: int = HALF_WIDTH_PX, half_cols: int = HALF_LENGTH_PX) -> np.ndarray:
    """float32 [256, 256] mask of the cells rows row-half_rows..row+half_rows x cols col-half_cols..col+half_cols."""
    m = np.zeros((256, 256), np.float32)
    m[max(row - half_rows, 0) : max(row + half_rows + 1, 0), max(col - half_cols, 0) : max(col + half_cols + 1, 0)] = 1
    return m


def points_per_cell(row: int, col: int) -> np.ndarray:
    """int64 [256, 256]: how many of the 768 points of a yaw-0, 10 x 4 px box centred on (row, col) land in each cell.

    Counted with exact rational offsets (10 i/47 - 5 along columns, 4 j/15 - 2 along rows), independently of the
    float32 pipeline.
    """
    along = np.zeros(2 * HALF_LENGTH_PX + 1, np.int64)
    for i in range(48):
        along[round(Fraction(10 * i, 47) - 5) + HALF_LENGTH_PX] += 1
    across = np.zeros(2 * HALF_WIDTH_PX + 1, np.int64)
    for j in range(16):
        across[round(Fraction(4 * j, 15) - 2) + HALF_WIDTH_PX] += 1
    out = np.zeros((256 + 40, 256 + 40), np.int64)  # padded so boxes at the edge can be placed, then cropped
    r0, c0 = row - HALF_WIDTH_PX + 20, col - HALF_LENGTH_PX + 20
    out[r0 : r0 + across.size, c0 : c0 + along.size] = np.outer(across, along)
    return out[20:-20, 20:-20]
