"""Render every channel group of one scene's input_2d as a labelled contact sheet (docs/images/channels_<group>.png).

Occupancy-like groups are drawn white on black; signed groups (z, velocities, lane direction) blue (< 0) to red (> 0)
scaled by the group's largest |value|; speed and box sizes black to yellow scaled by the group's maximum. The SDC's
output-grid crop is outlined in grey.

Usage:
    .venv/bin/python scripts/render_input_channels.py [--scenario FILE] [--grid paper] [--out docs/images] [--tile 384]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from occflow_data.raster import RasterConfig, rasterize_input_2d
from occflow_data.readers.womd import read_scenarios
from occflow_data.schema import INPUT_2D_CHANNELS, get_grid
from occflow_data.schema.channels import CHANNEL_GROUPS

SIGNED = {"z", "velocity_x", "velocity_y", "lane_direction"}
MAGNITUDE = {"speed", "box_size"}
DEFAULT_SCENE = (
    Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "womd" / "motion_data_one_scenario.tfrecord"
)


def colorize(channel: np.ndarray, group: str, scale: float) -> np.ndarray:
    """uint8 BGR [H, W, 3] of one channel."""
    if group in SIGNED:
        v = np.clip(channel / scale, -1, 1) if scale > 0 else channel * 0
        bgr = np.stack([np.maximum(-v, 0), np.zeros_like(v), np.maximum(v, 0)], -1)
        bgr[channel != 0] = 0.25 + 0.75 * bgr[channel != 0]  # keep small non-zero values visible
    elif group in MAGNITUDE:
        v = np.clip(channel / scale, 0, 1) if scale > 0 else channel * 0
        bgr = np.stack([np.zeros_like(v), v, v], -1)
        bgr[channel != 0] = 0.25 + 0.75 * bgr[channel != 0]
    else:
        bgr = np.repeat((channel != 0)[..., None].astype(np.float32), 3, -1)
    return (bgr * 255).astype(np.uint8)


def contact_sheet(x: np.ndarray, group: str, sl: slice, crop: tuple[int, int], tile: int, cols: int = 4) -> np.ndarray:
    """All channels of `group` as labelled tiles."""
    chans = list(range(sl.start, sl.stop))
    scale = float(np.abs(x[sl]).max())
    tiles = []
    for c in chans:
        img = colorize(x[c], group, scale)
        lo, hi = crop
        cv2.rectangle(img, (lo, lo), (hi - 1, hi - 1), (90, 90, 90), 1)
        img = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_AREA)
        cv2.putText(
            img, f"{c}: {INPUT_2D_CHANNELS[c]}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 0), 1, cv2.LINE_AA
        )
        tiles.append(img)
    if group in SIGNED | MAGNITUDE:
        cv2.putText(tiles[0], f"|max| = {scale:.2f}", (6, tile - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 0), 1)
    cols = min(cols, len(tiles))
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i : i + cols], axis=1) for i in range(0, len(tiles), cols)]
    return np.concatenate(rows, axis=0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENE)
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--out", type=Path, default=Path("docs/images"))
    ap.add_argument("--tile", type=int, default=384)
    args = ap.parse_args()
    grid = get_grid(args.grid)
    x = rasterize_input_2d(read_scenarios(args.scenario)[0], grid, RasterConfig())
    args.out.mkdir(parents=True, exist_ok=True)
    for group, sl in CHANNEL_GROUPS.items():
        sheet = contact_sheet(x, group, sl, grid.crop, args.tile)
        cv2.imwrite(str(args.out / f"channels_{group}.png"), sheet, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(args.out / f"channels_{group}.png", sheet.shape)


if __name__ == "__main__":
    main()
