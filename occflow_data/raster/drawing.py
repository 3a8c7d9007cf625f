"""OpenCV drawing at sub-pixel precision: oriented boxes, polylines, filled polygons and discs on one raster.

Vertices are continuous pixel coordinates (col, row) with pixel centres at integers (GridPreset.sdc_frame_to_pixel)
and are passed to OpenCV as fixed-point integers with SHIFT fractional bits. OpenCV's fills also paint their outline,
so a shape covers the pixels whose centres lie inside it or within about half a pixel of its boundary; oriented boxes
are inset by half a pixel to undo that (a box then covers about the pixels whose centres it contains, and a box
smaller than a pixel still paints one pixel). Lines are painted an odd number of pixels wide (see
line_thickness_px).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

SHIFT = 8  # fractional bits of the fixed-point vertices handed to OpenCV (1/256 px)
_ONE = 1 << SHIFT
# |pixel coordinate| is clamped below this so fixed-point vertices fit int32 (far outside any raster).
_COORD_LIMIT = float(1 << 22)


def to_fixed(points_px: np.ndarray) -> np.ndarray:
    """Continuous pixel coordinates [..., 2] (col, row) -> int32 fixed-point vertices for OpenCV."""
    clamped = np.clip(np.asarray(points_px, np.float64), -_COORD_LIMIT, _COORD_LIMIT)
    return np.round(clamped * _ONE).astype(np.int32)


def apply_affine(affine: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Map SDC-frame metres (x', y') of any shape S through a 2x3 affine to pixel coordinates [*S, 2] (col, row)."""
    col = affine[0, 0] * x + affine[0, 1] * y + affine[0, 2]
    row = affine[1, 0] * x + affine[1, 1] * y + affine[1, 2]
    return np.stack([col, row], axis=-1)


def box_corners_px(
    affine: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    yaw: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    inset_px: float = 0.5,
) -> np.ndarray:
    """Corners of oriented boxes in pixel coordinates, inset by `inset_px` on every side.

    Args:
        affine: 2x3 SDC-frame metres -> pixel (col, row) transform with an isotropic scale.
        x, y, yaw, length, width: arrays of one shape S: box centre (m), heading (rad, SDC frame), size (m).
        inset_px: pixels taken off each side (clamped so a box never turns inside out).

    Returns:
        float64 [*S, 4, 2] corners (col, row), in order around the box.
    """
    scale = float(np.hypot(affine[0, 0], affine[1, 0]))
    inset_m = inset_px / scale
    half_l = np.maximum(np.asarray(length, np.float64) / 2 - inset_m, 0.0)
    half_w = np.maximum(np.asarray(width, np.float64) / 2 - inset_m, 0.0)
    c, s = np.cos(yaw), np.sin(yaw)
    # Corner offsets in the SDC frame: +-half_l along the heading, +-half_w across it.
    signs_l = np.array([1.0, -1.0, -1.0, 1.0])
    signs_w = np.array([1.0, 1.0, -1.0, -1.0])
    dl = half_l[..., None] * signs_l
    dw = half_w[..., None] * signs_w
    cx = np.asarray(x, np.float64)[..., None] + dl * c[..., None] - dw * s[..., None]
    cy = np.asarray(y, np.float64)[..., None] + dl * s[..., None] + dw * c[..., None]
    return apply_affine(affine, cx, cy)


def fill_box(images: Sequence[np.ndarray], corners_fixed: np.ndarray, values: Sequence[float]) -> None:
    """Fill one convex quad (int32 [4, 2] fixed-point) into each image with its value, in place."""
    for img, v in zip(images, values):
        cv2.fillConvexPoly(img, corners_fixed, float(v), cv2.LINE_8, SHIFT)


def fill_boxes(images: Sequence[np.ndarray], boxes_fixed: np.ndarray, values: np.ndarray | float) -> None:
    """Fill convex quads (int32 [K, 4, 2] fixed-point) into each image in order, so a later box wins a shared pixel.

    Args:
        images: the rasters, drawn in place.
        boxes_fixed: the quads, in drawing order.
        values: [K, len(images)] (box k gets values[k, j] in image j), or one value for every box and image.
    """
    fill, line_type = cv2.fillConvexPoly, cv2.LINE_8
    boxes = list(boxes_fixed)
    if np.ndim(values) == 0:
        columns = [[float(values)] * len(boxes)] * len(images)
    else:
        columns = np.asarray(values, np.float64).T.tolist()
    for img, column in zip(images, columns):
        for box, v in zip(boxes, column):
            fill(img, box, v, line_type, SHIFT)


def line_thickness_px(width_m: float, pixels_per_meter: float) -> int:
    """OpenCV thickness that paints a line closest to `width_m` wide.

    OpenCV paints thickness 1 one pixel wide and thicker lines wider than asked (2 -> 3 px, 3 -> 5 px, 5 -> 7 px),
    so the painted width is an odd number of pixels: take the odd width nearest to `width_m` and its thickness.
    """
    odd = max(1, 1 + 2 * int(round((width_m * pixels_per_meter - 1) / 2)))
    return 1 if odd == 1 else 2 if odd == 3 else odd - 2


def draw_polylines(img: np.ndarray, polylines: list[np.ndarray], value: float, thickness: int) -> None:
    """Draw open polylines (each int32 [n, 2] fixed-point, n >= 1) in one OpenCV call, in place."""
    if polylines:
        cv2.polylines(img, polylines, False, float(value), thickness, cv2.LINE_8, SHIFT)


def fill_polygons(img: np.ndarray, polygons: list[np.ndarray], value: float) -> None:
    """Fill polygons (each int32 [n, 2] fixed-point) one call each, so overlapping polygons don't cancel out."""
    for poly in polygons:
        cv2.fillPoly(img, [poly], float(value), cv2.LINE_8, SHIFT)


def fill_discs(img: np.ndarray, centers_fixed: np.ndarray, radius_px: float, value: float) -> None:
    """Fill discs of `radius_px` at int32 [n, 2] fixed-point centres (radius inset by half a pixel), in place."""
    r = int(round(max(radius_px - 0.5, 0.0) * _ONE))
    for col, row in centers_fixed.tolist():
        cv2.circle(img, (col, row), r, float(value), -1, cv2.LINE_8, SHIFT)


def draw_segment_ids(img: np.ndarray, starts_fixed: np.ndarray, ends_fixed: np.ndarray, thickness: int) -> None:
    """Draw segment k (int32 [K, 2] fixed-point ends) with value k + 1 into an integer id image (uint16 or int32,
    holding K); later segments win."""
    line, line_type = cv2.line, cv2.LINE_8
    for k, (c0, r0, c1, r1) in enumerate(np.concatenate([starts_fixed, ends_fixed], axis=1).tolist(), start=1):
        line(img, (c0, r0), (c1, r1), k, thickness, line_type, SHIFT)
