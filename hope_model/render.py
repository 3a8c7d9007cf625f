"""Pictures of predictions: a PNG per waypoint (truth vs prediction, occupancy and flow) and an animated GIF.

Each waypoint frame is a 2 x 2 panel of 256 x 256 images (shown at `scale`): top row occupancy (observed in cyan,
occluded in red; truth left, prediction right), bottom row flow on the colour wheel (hue = direction of the
backward displacement (dx, dy), brightness = its length relative to `max_flow` pixels; the predicted flow is dimmed
by the predicted occupancy so empty cells stay dark). Rows and columns are the output grid's: the SDC, marked by a
white cross, is at row 192, col 128 facing up.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image, ImageDraw

from occflow_data.schema.grids import NUM_WAYPOINTS, SDC_COL, SDC_ROW
from occflow_data.schema.ids import id_filename

DEFAULT_MAX_FLOW = 16.0  # pixels per second of backward displacement at full brightness


def flow_to_rgb(flow: np.ndarray, max_flow: float = DEFAULT_MAX_FLOW, weight: np.ndarray | None = None) -> np.ndarray:
    """Colour-wheel picture of a flow field.

    Args:
        flow: float [H, W, 2] (dx, dy) in pixels.
        max_flow: length shown at full brightness.
        weight: optional [H, W] in [0, 1] multiplying the brightness.

    Returns:
        uint8 [H, W, 3] RGB.
    """
    dx, dy = flow[..., 0].astype(np.float32), flow[..., 1].astype(np.float32)
    angle = (np.degrees(np.arctan2(dy, dx)) % 360.0) / 2.0  # OpenCV hue is 0..180
    value = np.clip(np.hypot(dx, dy) / max_flow, 0.0, 1.0)
    if weight is not None:
        value = value * np.clip(weight, 0.0, 1.0)
    hsv = np.stack([angle, np.full_like(angle, 255.0), value * 255.0], axis=-1).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def occupancy_to_rgb(observed: np.ndarray, occluded: np.ndarray) -> np.ndarray:
    """uint8 [H, W, 3]: observed occupancy in cyan (green + blue), occluded in red, both in [0, 1]."""
    o = np.clip(observed, 0.0, 1.0)
    c = np.clip(occluded, 0.0, 1.0)
    return (np.stack([c, o, o], axis=-1) * 255.0 + 0.5).astype(np.uint8)


def _mark_sdc(img: np.ndarray) -> np.ndarray:
    img = img.copy()
    img[SDC_ROW, max(0, SDC_COL - 3) : SDC_COL + 4] = 255
    img[max(0, SDC_ROW - 3) : SDC_ROW + 4, SDC_COL] = 255
    return img


def waypoint_frame(pred: dict, k: int, truth: dict | None = None, scale: int = 2, max_flow: float = DEFAULT_MAX_FLOW) -> Image.Image:
    """The 2 x 2 (or 1 x 2 without truth) picture of waypoint k of one scenario.

    Args:
        pred: observed_occupancy, occluded_occupancy [8, H, W] in [0, 1] and flow [8, H, W, 2].
        truth: the same keys from the ground truth, or None.
    """
    p_occ = occupancy_to_rgb(pred["observed_occupancy"][k], pred["occluded_occupancy"][k])
    p_weight = np.clip(pred["observed_occupancy"][k] + pred["occluded_occupancy"][k], 0.0, 1.0)
    p_flow = flow_to_rgb(pred["flow"][k], max_flow, weight=p_weight)
    columns = [("prediction", p_occ, p_flow)]
    if truth is not None:
        t_occ = occupancy_to_rgb(truth["observed_occupancy"][k], truth["occluded_occupancy"][k])
        t_flow = flow_to_rgb(truth["flow"][k], max_flow)
        columns.insert(0, ("truth", t_occ, t_flow))
    h, w = p_occ.shape[:2]
    label_h = 14
    canvas = np.zeros((label_h + 2 * h * scale, len(columns) * w * scale, 3), np.uint8)
    for i, (_, occ, flow) in enumerate(columns):
        for j, img in enumerate((occ, flow)):
            big = np.kron(_mark_sdc(img), np.ones((scale, scale, 1), np.uint8))
            canvas[label_h + j * h * scale : label_h + (j + 1) * h * scale, i * w * scale : (i + 1) * w * scale] = big
    im = Image.fromarray(canvas)
    draw = ImageDraw.Draw(im)
    for i, (name, _, _) in enumerate(columns):
        draw.text((i * w * scale + 4, 1), f"{name}  t+{k + 1}s", fill=(255, 255, 255))
    return im


def save_prediction_pictures(
    out_dir: str | Path, scenario_id: str, pred: dict, truth: dict | None = None, scale: int = 2
) -> list[Path]:
    """Write OUT/<id>_wp<k>.png for the 8 waypoints and OUT/<id>.gif animating them; returns the paths.

    <id> is `schema.ids.id_filename(scenario_id)`: a WOMD id as it is; an id from the data never names a path
    outside OUT. Without `truth` (a test-split scene) the truth panels stay empty.
    """
    out = Path(out_dir)
    name = id_filename(scenario_id)
    out.mkdir(parents=True, exist_ok=True)
    frames = [waypoint_frame(pred, k, truth, scale) for k in range(NUM_WAYPOINTS)]
    paths = []
    for k, frame in enumerate(frames):
        paths.append(out / f"{name}_wp{k}.png")
        frame.save(paths[-1])
    gif = out / f"{name}.gif"
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=500, loop=0)
    return paths + [gif]
