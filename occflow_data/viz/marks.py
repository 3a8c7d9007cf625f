"""Vector marks drawn on a finished uint8 image: SDC marker, output-region crop, scale bar, outlines, flow arrows."""

from __future__ import annotations

import cv2
import numpy as np

from . import style
from .frame import Frame


def _rgb(colour) -> tuple[int, int, int]:
    """A float colour as the 0..255 tuple cv2 draws with (the images here are RGB)."""
    return tuple(int(round(c * 255)) for c in colour)


def sdc(img: np.ndarray, frame: Frame) -> np.ndarray:
    """A white triangle with a black edge at the SDC, pointing up (its heading)."""
    x, y = frame.sdc_px
    h = max(6.0, 3.0 * frame.pixels_per_meter)  # about 3 m long, at least 6 px
    pts = np.array([[x, y - 0.6 * h], [x - 0.4 * h, y + 0.4 * h], [x + 0.4 * h, y + 0.4 * h]])
    pts = np.rint(pts * 4).astype(np.int32)  # 2 fractional bits
    cv2.fillPoly(img, [pts], _rgb(style.SDC_FILL), cv2.LINE_AA, shift=2)
    cv2.polylines(img, [pts], True, _rgb(style.SDC_LINE), 1, cv2.LINE_AA, shift=2)
    return img


def crop(img: np.ndarray, frame: Frame, dash: int = 6) -> np.ndarray:
    """A dashed square around the output region of an input-grid view (nothing when the view is the output grid)."""
    if frame.margin == 0:
        return img
    x0, y0, x1, y1 = frame.output_region_px()
    colour = _rgb(style.CROP_LINE)
    for a, b, fixed, horizontal in ((x0, x1, y0, True), (x0, x1, y1, True), (y0, y1, x0, False), (y0, y1, x1, False)):
        for s in range(a, b, 2 * dash):
            e = min(s + dash, b)
            p, q = ((s, fixed), (e, fixed)) if horizontal else ((fixed, s), (fixed, e))
            cv2.line(img, p, q, colour, 1, cv2.LINE_AA)
    return img


def scale_bar(img: np.ndarray, frame: Frame, meters: float | None = None) -> np.ndarray:
    """A bar of `meters` (default: 10 or 20 m, about a fifth of the view) at the bottom left, labelled."""
    from PIL import Image, ImageDraw

    if meters is None:
        meters = 20.0 if frame.extent_m >= 100 else 10.0
    length = int(round(meters * frame.pixels_per_meter))
    x0, y = 6, img.shape[0] - 8
    colour = _rgb(style.TEXT)
    cv2.rectangle(img, (x0, y - 2), (x0 + length, y), colour, -1)
    pil = Image.fromarray(img)
    ImageDraw.Draw(pil).text((x0, y - 4), f"{meters:g} m", fill=colour, font=style.font(11), anchor="lb")
    img[:] = np.asarray(pil)
    return img


def outline(img: np.ndarray, mask: np.ndarray, colour, thickness: int = 1) -> np.ndarray:
    """The edges of a boolean mask of the image's size."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, contours, -1, _rgb(colour), thickness, cv2.LINE_AA)
    return img


def block_means(vec: np.ndarray, weight: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean of a [N, N, 2] field and the mean weight over each block x block tile (N divisible by block)."""
    n = weight.shape[0] // block
    w = weight[: n * block, : n * block].reshape(n, block, n, block).sum(axis=(1, 3))
    v = (vec[: n * block, : n * block] * weight[: n * block, : n * block, None]).reshape(n, block, n, block, 2)
    v = v.sum(axis=(1, 3)) / np.maximum(w, 1e-9)[..., None]
    return v, w / (block * block)


def flow_arrows(img: np.ndarray, frame: Frame, flow: np.ndarray, weight: np.ndarray, min_weight: float = 0.5,
                min_cells: int = 4, min_move: float = 2.0) -> np.ndarray:
    """One motion arrow per blob of an output-grid flow field: for each connected region where `weight` (occupancy
    or probability) >= `min_weight` and at least `min_cells` cells large, an arrow from where its occupant was 1 s
    earlier (centroid + weighted mean flow) to where it is (the centroid), to scale; moves under `min_move` cells
    (standing agents) get none."""
    w = np.asarray(weight, np.float32)
    mask = (w >= min_weight).astype(np.uint8)
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    if n <= 1:
        return img
    lab = labels.ravel()
    wt = np.where(mask.ravel() > 0, w.ravel(), 0.0)
    rows, cols = np.indices(mask.shape)
    f = np.asarray(flow, np.float32).reshape(-1, 2)
    total = np.bincount(lab, weights=wt, minlength=n)
    cells = np.bincount(lab, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = [np.bincount(lab, weights=wt * v, minlength=n) / total
                for v in (rows.ravel(), cols.ravel(), f[:, 0], f[:, 1])]
    r, c, dx, dy = (m[1:] for m in mean)
    keep = (cells[1:] >= min_cells) & (np.hypot(dx, dy) >= min_move) & np.isfinite(dx)
    hx, hy = frame.cell_to_px(r[keep], c[keep])
    tx, ty = frame.cell_to_px(r[keep] + dy[keep], c[keep] + dx[keep])
    colour = _rgb(style.ARROW)
    for x0, y0, x1, y1 in zip(tx, ty, hx, hy):
        length = float(np.hypot(x1 - x0, y1 - y0))
        tip = min(0.45, 6.0 / max(length, 1e-6))
        cv2.arrowedLine(img, (int(round(x0)), int(round(y0))), (int(round(x1)), int(round(y1))), colour, 1,
                        cv2.LINE_AA, tipLength=tip)
    return img


def direction_arrows(img: np.ndarray, frame: Frame, cos: np.ndarray, sin: np.ndarray, mask: np.ndarray,
                     spacing_px: int = 14, length_px: float = 9.0) -> np.ndarray:
    """Unit-direction arrows (e.g. lane directions, SDC frame: +x' right, +y' up) every `spacing_px` pixels where
    `mask` is set; cos, sin, mask already fitted to the image."""
    s = spacing_px
    vec = np.stack([cos, -sin], -1).astype(np.float32)  # image axes: y grows down
    v, w = block_means(vec, mask.astype(np.float32), s)
    rows, cols = np.nonzero(w > 0.02)
    norm = np.hypot(v[rows, cols, 0], v[rows, cols, 1])
    keep = norm > 0.5  # opposite directions in one tile cancel: skip those tiles
    colour = _rgb(style.ARROW)
    for r, c, ux, uy, m in zip(rows[keep], cols[keep], v[rows, cols, 0][keep], v[rows, cols, 1][keep], norm[keep]):
        cx, cy = c * s + s / 2.0, r * s + s / 2.0
        ux, uy = ux / m * length_px / 2, uy / m * length_px / 2
        cv2.arrowedLine(img, (int(round(cx - ux)), int(round(cy - uy))), (int(round(cx + ux)), int(round(cy + uy))),
                        colour, 1, cv2.LINE_AA, tipLength=0.4)
    return img
