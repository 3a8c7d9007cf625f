"""Pictures over the waypoints of any model's prediction: overlay, truth-vs-prediction frames, filmstrip, GIF.

The overlay is one frame per waypoint: road, the agents' history, the predicted occupancy filled (opacity =
probability; where both classes are predicted, the likelier one's colour) and the true occupancy outlined in the
same hue. A compare frame puts truth and prediction side by side, a row each for observed occupancy, occluded
occupancy and flow, with the overlay beside them. A prediction is a dict observed_occupancy,
occluded_occupancy [K, 256, 256] in [0, 1] and flow [K, 256, 256, 2] (dx, dy) in cells, e.g. a model's output or
`read_submission(...)[scenario_id]`; K is the dataset's waypoint count (8 for WOMD, 6 for Argoverse 2), the
truth's where there is one.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from PIL import Image

from ..schema.channels import INPUT_3D_TIME_STEPS
from ..schema.ids import id_filename
from . import layers, legends, marks, style
from .figure import Panel, compose, save_gif, save_png
from .frame import Frame, fit
from .panels import flow_image, flow_legend, occupancy_image, road_base, truth_flow_max
from .scene import Scene

PREDICTION_KEYS = ("observed_occupancy", "occluded_occupancy", "flow")


def check_prediction(prediction: Mapping, num_waypoints: int | None = None) -> dict[str, np.ndarray]:
    """The prediction's arrays as float32; ValueError on a missing key or a wrong shape (K = `num_waypoints`, the
    truth's, when given; else the prediction's own, the same in every array)."""
    out = {}
    for k in PREDICTION_KEYS:
        if k not in prediction:
            raise ValueError(f"prediction lacks {k!r}; it needs {list(PREDICTION_KEYS)}")
        a = np.asarray(prediction[k], np.float32)
        if num_waypoints is None:
            num_waypoints = a.shape[0] if a.ndim else 0
        want = (num_waypoints, 256, 256) + ((2,) if k == "flow" else ())
        if a.shape != want or num_waypoints < 1:
            raise ValueError(f"prediction[{k!r}] must have shape {want}, got {a.shape}")
        out[k] = a
    return out


def _num_waypoints(scene: Scene, prediction: Mapping | None) -> int:
    """K of the pictures: the truth's, else the prediction's, else the grid's timeline."""
    if scene.truth:
        return scene.num_waypoints
    if prediction is not None:
        return int(np.shape(prediction["observed_occupancy"])[0])
    if scene.num_waypoints is None:
        raise ValueError(f"scenario {scene.scenario_id}: nothing to draw (no truth, no prediction)")
    return scene.num_waypoints


def _history_layer(scene: Scene, frame: Frame, img: np.ndarray) -> np.ndarray:
    hist = scene.history_stack("output")
    if hist is None:
        return img
    return layers.history(img, fit(layers.last_step(hist), frame.size, masks=True), INPUT_3D_TIME_STEPS)


def overlay_image(scene: Scene, k: int, prediction: Mapping | None = None, scale: float = 2.0,
                  classes: tuple[str, ...] = ("observed", "occluded")) -> np.ndarray:
    """uint8 [256 scale, 256 scale, 3]: road + history + predicted occupancy (filled) + true occupancy (outlined)
    at waypoint k (0..7, i.e. k + 1 s ahead), for `classes` (observed, occluded or both). Without a prediction the
    truth is filled instead."""
    frame = Frame.output(scale)
    img = _history_layer(scene, frame, road_base(scene, frame, "output"))
    t = scene.truth
    keys = [f"{c}_occupancy" for c in ("observed", "occluded")]
    source, weight = (prediction, 1.0) if prediction is not None else (t, 0.6)
    if source:
        grids = [weight * fit(np.asarray(source[key][k], np.float32), frame.size) if c in classes else None
                 for c, key in zip(("observed", "occluded"), keys)]
        img = layers.occupancy(img, *grids)
    out = layers.to_uint8(img)
    if t:
        for c, key, colour in (("observed", keys[0], style.OBSERVED_LINE), ("occluded", keys[1], style.OCCLUDED_LINE)):
            if c in classes:
                marks.outline(out, fit(np.asarray(t[key][k]) > 0, frame.size, masks=True), colour, 1)
    marks.sdc(out, frame)
    marks.scale_bar(out, frame)
    return out


def overlay_legend_entries(predicted: bool) -> list[tuple[str, tuple, str]]:
    """The overlay view's swatches (label, colour, kind): each probability ramp in its own hue, with its range (a
    grey ramp for both read as a third category beside the blue and orange fills)."""
    if predicted:
        return [("predicted observed, probability 0 (white) to 1", style.OBSERVED, "ramp"),
                ("predicted occluded, 0 to 1", style.OCCLUDED, "ramp"),
                ("true observed", style.OBSERVED_LINE, "outline"), ("true occluded", style.OCCLUDED_LINE, "outline"),
                ("SDC", style.SDC_LINE, "sdc")]
    return [("true observed", style.OBSERVED, "fill"), ("true occluded", style.OCCLUDED, "fill"),
            ("SDC", style.SDC_LINE, "sdc")]


def overlay_legend(width: int, predicted: bool) -> list[np.ndarray]:
    """Legend strips of the overlay view: the swatches, then the history ramp."""
    return [legends.swatches(width, overlay_legend_entries(predicted)), legends.history_bar(min(width, 300))]


def _hstack(strips: list[np.ndarray], gap: int = 24) -> np.ndarray:
    """Legend strips side by side (top-aligned, background-padded)."""
    h = max(s.shape[0] for s in strips)
    bg = layers.to_uint8(np.asarray(style.BACKGROUND, np.float32))
    out = []
    for i, s in enumerate(strips):
        pad = np.broadcast_to(bg, (h - s.shape[0], s.shape[1], 3))
        out.append(np.concatenate([s, pad], 0))
        if i < len(strips) - 1:
            out.append(np.broadcast_to(bg, (h, gap, 3)))
    return np.ascontiguousarray(np.concatenate(out, 1))


def _vstack(strips: list[np.ndarray]) -> np.ndarray:
    w = max(s.shape[1] for s in strips)
    bg = layers.to_uint8(np.asarray(style.BACKGROUND, np.float32))
    return np.ascontiguousarray(np.concatenate(
        [np.concatenate([s, np.broadcast_to(bg, (s.shape[0], w - s.shape[1], 3))], 1) for s in strips], 0))


def compare_frame(scene: Scene, k: int, prediction: Mapping | None = None, scale: float = 2.0,
                  flow_max: float | None = None) -> Image.Image:
    """Waypoint k of one scenario: rows observed occupancy, occluded occupancy (truth | prediction | overlay each)
    and flow (truth | prediction).

    Args:
        scene: the scenario (its truth may be None, e.g. for the test split: then only the prediction is drawn).
        k: waypoint 0..K-1 (k + 1 s after the current step; K = 8 for WOMD, 6 for Argoverse 2).
        prediction: the model's arrays (see the module doc), or None to draw the truth alone.
        scale: image pixels per output cell.
        flow_max: the flow colour bar's end in m/s (default: the scenario's fastest true flow, rounded up).
    """
    count = _num_waypoints(scene, prediction)
    pred = None if prediction is None else check_prediction(prediction, count)
    frame = Frame.output(scale)
    t = scene.truth
    vmax = flow_max if flow_max is not None else (truth_flow_max(t) if t else truth_flow_max(pred))
    when = f"t + {k + 1} s"
    rows: list[list[Panel]] = []
    zeros = np.zeros((count, 256, 256), np.float32)
    for c in ("observed", "occluded"):  # one row each: two translucent hues in one panel would blend
        row = []
        for name, arrays in (("truth", t), ("prediction", pred)):
            if arrays:
                grid = np.asarray(arrays.get(f"{c}_occupancy", zeros)[k], np.float32)
                row.append(Panel(f"{name}: {c}, {when}", occupancy_image(
                    scene, frame, grid if c == "observed" else None, grid if c == "occluded" else None)))
        if pred is not None and t:
            row.append(Panel(f"overlay: {c}, {when}", overlay_image(scene, k, pred, scale, classes=(c,))))
        rows.append(row)
    flow_row: list[Panel] = []
    for name, arrays in (("truth", t), ("prediction", pred)):
        if arrays and "flow" in arrays:
            w = np.clip(np.asarray(arrays["observed_occupancy"][k], np.float32)
                        + np.asarray(arrays.get("occluded_occupancy", zeros)[k], np.float32), 0, 1)
            flow_row.append(Panel(f"{name}: flow, {when}", flow_image(scene, frame, arrays["flow"][k], w, vmax)))
    rows.append(flow_row)
    kind, scale_note = ("ramp", ", probability 0 (white) to 1") if pred is not None else ("fill", "")
    occ_legend = [legends.swatches(frame.size, [(f"observed{scale_note}", style.OBSERVED, kind),
                                                ("occluded" + (", 0 to 1" if scale_note else ""), style.OCCLUDED, kind),
                                                ("SDC", style.SDC_LINE, "sdc")])]
    strips = [_vstack(occ_legend), _vstack(flow_legend(frame.size, vmax))]
    if pred is not None and t:
        strips.append(_vstack(overlay_legend(frame.size, True)[:1] + [legends.history_bar(frame.size)]))
    legend = _hstack(strips)
    return compose(rows, header=f"scenario {scene.scenario_id}  |  waypoint {k + 1} of {count}: {when}",
                   footer=legend)


def filmstrip(scene: Scene, prediction: Mapping | None = None, scale: float = 1.0, columns: int = 4) -> Image.Image:
    """The overlay at every waypoint, `columns` per row, with one legend."""
    count = _num_waypoints(scene, prediction)
    pred = None if prediction is None else check_prediction(prediction, count)
    panels = [Panel(f"t + {k + 1} s", overlay_image(scene, k, pred, scale)) for k in range(count)]
    rows = [panels[i : i + columns] for i in range(0, len(panels), columns)]
    width = min(640, columns * Frame.output(scale).size)
    what = "prediction (filled) vs truth (outlined)" if pred is not None and scene.truth else (
        "prediction" if pred is not None else "ground truth")
    return compose(rows, header=f"scenario {scene.scenario_id}  |  {what} over the {count} waypoints",
                   footer=_vstack(overlay_legend(width, pred is not None and bool(scene.truth))))


def overlay_frames(scene: Scene, prediction: Mapping | None = None, scale: float = 2.0) -> list[Image.Image]:
    """One titled overlay picture per waypoint (for an animation)."""
    count = _num_waypoints(scene, prediction)
    pred = None if prediction is None else check_prediction(prediction, count)
    frame = Frame.output(scale)
    legend = _vstack(overlay_legend(frame.size, pred is not None and bool(scene.truth)))
    return [compose([[Panel(f"scenario {scene.scenario_id}  |  t + {k + 1} s", overlay_image(scene, k, pred, scale))]],
                    footer=legend) for k in range(count)]


def save_prediction_pictures(out_dir: str | Path, scene: Scene, prediction: Mapping | None,
                             scale: float = 2.0) -> list[Path]:
    """Write, for one scenario, OUT/<id>_wp<k>.png (compare frame of waypoint k = 1..K, K the dataset's waypoint
    count: the number its title gives, "waypoint k of K"), OUT/<id>.gif (those K
    frames animated) and OUT/<id>_overlay.png (the filmstrip); <id> is schema.ids.id_filename(scenario_id).
    Returns the paths in that order."""
    out = Path(out_dir)
    name = id_filename(scene.scenario_id)
    flow_max = truth_flow_max(scene.truth) if scene.truth else None
    frames = [compare_frame(scene, k, prediction, scale, flow_max) for k in range(_num_waypoints(scene, prediction))]
    paths = [save_png(f, out / f"{name}_wp{k}.png") for k, f in enumerate(frames, start=1)]
    paths.append(save_gif(frames, out / f"{name}.gif"))
    paths.append(save_png(filmstrip(scene, prediction, scale=max(scale / 2, 1.0)), out / f"{name}_overlay.png"))
    return paths
