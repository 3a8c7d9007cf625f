"""Draw one sample as a PNG: input channel groups, 3D occupancy over time, GT occupancy and flow (HSV wheel)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..schema import channels as ch

TILE = 160
COLUMNS = 9
FLOW_SATURATION_PX = 16.0  # flow magnitude shown at full brightness


def _fit(img: np.ndarray) -> np.ndarray:
    """Any HxW or HxWx3 float image in [0, 1] -> TILE x TILE x 3 uint8 (area-averaged, so thin lines stay visible)."""
    img = np.clip(np.nan_to_num(img.astype(np.float32)), 0, 1)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    interp = cv2.INTER_AREA if img.shape[0] > TILE else cv2.INTER_NEAREST
    img = cv2.resize(img, (TILE, TILE), interpolation=interp)
    return (img * 255).round().astype(np.uint8)


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    tile = tile.copy()
    cv2.rectangle(tile, (0, 0), (TILE - 1, 13), (40, 40, 40), -1)
    cv2.putText(tile, text, (2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (255, 255, 255), 1, cv2.LINE_AA)
    cv2.rectangle(tile, (0, 0), (TILE - 1, TILE - 1), (90, 90, 90), 1)
    return tile


def _time_colour(stack: np.ndarray) -> np.ndarray:
    """[T, H, W] occupancy -> RGB: later steps drawn over earlier, blue (oldest) to yellow (current)."""
    t_n = stack.shape[0]
    out = np.zeros(stack.shape[1:] + (3,), np.float32)
    for t in range(t_n):
        a = t / max(t_n - 1, 1)
        colour = np.array([a, 0.3 + 0.7 * a, 1.0 - a], np.float32)
        out[stack[t] > 0] = colour
    return out


def _palette(stack: np.ndarray) -> np.ndarray:
    """[K, H, W] channels -> RGB with a fixed colour per channel (later channels on top)."""
    k = stack.shape[0]
    hues = (np.arange(k) * 180 // max(k, 1)).astype(np.uint8)
    colours = cv2.cvtColor(np.stack([hues, np.full(k, 220, np.uint8), np.full(k, 255, np.uint8)], 1)[None],
                           cv2.COLOR_HSV2RGB)[0] / 255.0
    out = np.zeros(stack.shape[1:] + (3,), np.float32)
    for i in range(k):
        out[stack[i] != 0] = colours[i]
    return out


def _scaled(a: np.ndarray) -> np.ndarray:
    """Symmetric scaling of signed values around grey; zeros black."""
    m = float(np.nanmax(np.abs(a))) if a.size else 0.0
    out = np.where(a != 0, 0.5 + 0.5 * a / (m or 1.0), 0.0)
    return out


def flow_to_rgb(dx: np.ndarray, dy: np.ndarray, saturation_px: float = FLOW_SATURATION_PX) -> np.ndarray:
    """Flow (pixels) -> RGB float: hue = direction, brightness = magnitude (full at `saturation_px`); zero is black."""
    ang = (np.degrees(np.arctan2(dy, dx)) % 360) / 2  # OpenCV hue 0..180
    mag = np.clip(np.hypot(dx, dy) / saturation_px, 0, 1)
    hsv = np.stack([ang, np.ones_like(ang) * 255, mag * 255], -1).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB).astype(np.float32) / 255.0


def flow_wheel() -> np.ndarray:
    """The legend: the colour of every flow (dx, dy) up to FLOW_SATURATION_PX, x right, y down (image axes)."""
    r = np.linspace(-1, 1, TILE) * FLOW_SATURATION_PX
    dx, dy = np.meshgrid(r, r)
    rgb = flow_to_rgb(dx, dy)
    rgb[np.hypot(dx, dy) > FLOW_SATURATION_PX] = 0.15
    tile = _fit(rgb)
    c = TILE // 2
    for text, pos in (("+dx", (TILE - 22, c - 3)), ("+dy", (c - 8, TILE - 18)), ("-dx", (2, c - 3)), ("-dy", (c - 8, 24))):
        cv2.putText(tile, text, pos, cv2.FONT_HERSHEY_SIMPLEX, 0.33, (255, 255, 255), 1, cv2.LINE_AA)
    return _label(tile, f"flow wheel, |f|={FLOW_SATURATION_PX:.0f}px")


def _input_tiles(x: np.ndarray) -> list[np.ndarray]:
    t = ch.HISTORY[-1]
    tiles = [
        ("vehicles t0..10", _time_colour(x[ch.VEHICLE_OCCUPANCY])),
        ("ped+cyc t0..10", _time_colour(x[ch.PED_CYCLIST_OCCUPANCY])),
        ("speed t10", x[ch.SPEED.start + t] / max(float(np.nanmax(x[ch.SPEED])) if x.size else 1.0, 1e-6)),
        ("velocity x,y t10", np.stack([_scaled(x[ch.VELOCITY_X.start + t]), _scaled(x[ch.VELOCITY_Y.start + t]),
                                       np.zeros(x.shape[1:], np.float32)], -1)),
        ("z t10", _scaled(x[ch.Z.start + t])),
        ("w,h,l", np.stack([x[c] / max(float(np.nanmax(x[c])), 1e-6) for c in (ch.WIDTH, ch.HEIGHT, ch.LENGTH)], -1)),
        ("road types (+all grey)", np.maximum(_palette(x[ch.ROAD_TYPES]), 0.35 * (x[ch.ROAD_ALL] != 0)[..., None])),
        ("traffic lights", _palette(x[ch.TRAFFIC_LIGHTS])),
        ("lane direction", flow_to_rgb(x[ch.LANE_DIR_COS], -x[ch.LANE_DIR_SIN], 1.0)),
    ]
    return [_label(_fit(img), name) for name, img in tiles]


def _voxel_tiles(coords: np.ndarray, feats: np.ndarray, size: int) -> list[np.ndarray]:
    t_n = int(coords[:, 0].max()) + 1 if len(coords) else 11
    agents = np.zeros((t_n, size, size), np.float32)
    road = np.zeros((3, size, size), np.float32)
    for j in range(3):
        sel = feats[:, j] != 0
        agents[coords[sel, 0], coords[sel, 1], coords[sel, 2]] = 1
        sel = feats[:, 3 + j] != 0
        road[j, coords[sel, 1], coords[sel, 2]] = 1
    tiles = [_label(_fit(np.maximum(_time_colour(agents), 0.3 * road.transpose(1, 2, 0))), "3D agents over t + road")]
    tiles.append(_label(_fit(road.transpose(1, 2, 0)), "3D road: centre,edge,other"))
    for t in np.linspace(0, t_n - 1, COLUMNS - 2).round().astype(int):
        tiles.append(_label(_fit(agents[t]), f"3D agents t={t}"))
    return tiles


def render_sample(sample: dict, out: Path, agent_class: str = "vehicles") -> Path:
    """Write a PNG of one sample to `out` (rows: 2D inputs, 3D voxels, GT occupancy, GT flow); returns `out`."""
    rows = []
    blank = np.zeros((TILE, TILE, 3), np.uint8)
    x = sample.get("input_2d")
    if isinstance(x, np.ndarray) and x.ndim == 3 and x.shape[0] == len(ch.INPUT_2D_CHANNELS):
        rows.append(_input_tiles(x))
    coords, feats = sample.get("input_3d_coords"), sample.get("input_3d_feats")
    if isinstance(coords, np.ndarray) and isinstance(feats, np.ndarray) and feats.ndim == 2 and feats.shape[1] == 6:
        size = int(x.shape[-1]) if isinstance(x, np.ndarray) else int(coords[:, 1:].max() + 1 if len(coords) else 1)
        rows.append(_voxel_tiles(coords, feats, size))
    obs, occl = sample.get(f"gt_{agent_class}_observed_occupancy"), sample.get(f"gt_{agent_class}_occluded_occupancy")
    if isinstance(obs, np.ndarray):
        occl = np.zeros_like(obs) if occl is None else occl
        tiles = [_label(_fit(np.stack([np.maximum(obs[k], occl[k]), obs[k], obs[k]], -1)), f"GT occ k={k} (occluded red)")
                 for k in range(len(obs))]
        origin = sample.get(f"gt_{agent_class}_flow_origin_occupancy")
        tiles.append(_label(_fit(origin[0]) if isinstance(origin, np.ndarray) else blank, "flow origin k=0"))
        rows.append(tiles)
    flow = sample.get(f"gt_{agent_class}_flow")
    if isinstance(flow, np.ndarray):
        rows.append([_label(_fit(flow_to_rgb(flow[k, ..., 0], flow[k, ..., 1])), f"GT flow k={k}")
                     for k in range(len(flow))] + [flow_wheel()])
    rows = [(r + [blank] * COLUMNS)[:COLUMNS] for r in rows] or [[blank] * COLUMNS]
    header = np.full((18, TILE * COLUMNS, 3), 20, np.uint8)
    cv2.putText(header, f"scenario {sample.get('scenario_id', '?')}", (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (255, 255, 255), 1, cv2.LINE_AA)
    img = np.concatenate([header] + [np.concatenate(r, axis=1) for r in rows], axis=0)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {out}")
    return out
