"""Flow-grounded warping of the true flow-origin occupancy by a predicted flow (SPEC §4).

The arithmetic of `_flow_warp` in waymo-open-dataset-tf-2-11-0==1.6.1 `occupancy_flow_metrics.py`, which calls
`tensorflow_graphics.image.transformer.sample(..., pixel_type=INTEGER)` and, through it,
`tensorflow_addons.image.interpolate_bilinear(indexing="xy")`, in float32 and in the same order:
the sample point of cell (row, col) is x = ((col + dx) + 1) + 1, y = ((row + dy) + 1) + 1 in an origin grid padded
twice by one zero cell a side; floor(x) is clamped to [0, W + 2] (W + 4 padded cells), alpha = x - floor clamped to
[0, 1], and the value is alpha_y * (bottom - top) + top with top = alpha_x * (tr - tl) + tl (bottom likewise).
Net effect: bilinear sampling with pixel centres at integer coordinates and zeros everywhere outside the grid.

Work is done one [H, W] plane at a time in reused scratch planes (they stay in cache), with the same bits as the
formula everywhere:
- a cell whose 4 corners are all zero (of either sign) comes out +0 whatever its alphas, so where few cells touch a
  non-zero corner (occupancy is sparse) only those are interpolated; otherwise the 4 corners of every cell are
  gathered by `cv2.remap(INTER_NEAREST)` at the clamped floors (an exact copy);
- where the whole flow plane is integral (always so for dequantized submissions), both alphas are 0 inside the grid
  and the value is the origin cell itself: one nearest-neighbour gather with zeros outside (a zero comes out +0, as
  the formula gives for origins without negative values).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..memory import thread_cached

_PAD = 2  # one zero border from the metric code, one from tensorflow_graphics' BorderType.ZERO
_QUAD = np.ones((2, 2), np.uint8)
_SPARSE_FRACTION = 0.25  # above this share of cells with a non-zero corner, interpolate every cell
_F0, _F1 = np.float32(0.0), np.float32(1.0)


class _WarpScratch:
    """Scratch planes of one grid size."""

    def __init__(self, h: int, w: int):
        self.padded = np.zeros((h + 2 * _PAD, w + 2 * _PAD), np.float32)  # the border is never written
        # full planes, not broadcast rows/columns: a contiguous add is several times faster
        self.cols = np.ascontiguousarray(np.broadcast_to(np.arange(w, dtype=np.float32)[None, :], (h, w)))
        self.rows = np.ascontiguousarray(np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)))
        self.ax, self.ay, self.fx, self.fy = (np.empty((h, w), np.float32) for _ in range(4))
        self.corners = tuple(np.empty((h, w), np.float32) for _ in range(4))
        self.dx, self.dy = np.empty((h, w), np.float32), np.empty((h, w), np.float32)
        self.same = np.empty((h, w), bool)
        self.nonzero = np.empty(self.padded.shape, bool)
        self.quad = np.empty(self.padded.shape, np.uint8)  # [y, x]: any of the 4 cells from (y, x) is non-zero
        self.touched = np.empty((h, w), np.uint8)


def warp_scratch(h: int, w: int) -> _WarpScratch:
    """This thread's scratch planes for an [h, w] grid (made once)."""
    return thread_cached(("warp_scratch", h, w), lambda: _WarpScratch(h, w))


def _axis_floor(index: np.ndarray, offset: np.ndarray, size_padded: int, coord: np.ndarray,
                floor: np.ndarray) -> None:
    """The padded float32 sample coordinate along one axis and its clamped floor, into `coord` and `floor`."""
    np.add(index, offset, out=coord)
    coord += _F1  # two separate float32 additions, as the reference does
    coord += _F1
    np.floor(coord, out=floor)
    np.clip(floor, _F0, np.float32(size_padded - 2), out=floor)


def _alpha(coord: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """clip(coord - floor, 0, 1), in place of `coord`."""
    coord -= floor
    return np.clip(coord, _F0, _F1, out=coord)


def _lerp(tl: np.ndarray, tr: np.ndarray, bl: np.ndarray, br: np.ndarray, ax: np.ndarray, ay: np.ndarray,
          out: np.ndarray) -> np.ndarray:
    """ay * (bottom - top) + top, top = ax * (tr - tl) + tl, bottom = ax * (br - bl) + bl; tr and br are overwritten."""
    np.subtract(tr, tl, out=tr)
    tr *= ax
    tr += tl
    np.subtract(br, bl, out=br)
    br *= ax
    br += bl
    np.subtract(br, tr, out=out)
    out *= ay
    out += tr
    return out


def _is_integral(a: np.ndarray, tmp: np.ndarray, same: np.ndarray) -> bool:
    sample = a.reshape(-1)[::97]  # a real-valued prediction fails here, at a fraction of the cost
    if not np.array_equal(np.floor(sample), sample):
        return False
    np.floor(a, out=tmp)
    np.equal(tmp, a, out=same)
    return bool(same.all())


def warp_plane(origin: np.ndarray, dx: np.ndarray, dy: np.ndarray, out: np.ndarray,
               integral: bool | None = None) -> np.ndarray:
    """Warp one plane: `out[r, c]` = `origin` sampled bilinearly at (c + dx, r + dy), zeros outside.

    Args:
      origin, dx, dy, out: float32 [H, W], C-contiguous; `out` may not alias the others.
      integral: whether dx and dy are all integers (checked when None); True selects the gather-only path.

    Returns:
      `out`.
    """
    warp_plane_support(origin, dx, dy, out, integral)
    return out


def warp_plane_support(origin: np.ndarray, dx: np.ndarray, dy: np.ndarray, out: np.ndarray,
                       integral: bool | None = None) -> np.ndarray | None:
    """`warp_plane`, returning besides the flat indices of the cells outside which `out` is +0 when they are few
    (at most a quarter of the cells), else None."""
    h, w = origin.shape
    s = warp_scratch(h, w)
    if integral is None:
        integral = _is_integral(dx, s.ax, s.same) and _is_integral(dy, s.ax, s.same)
    if integral:
        np.add(s.cols, dx, out=s.fx)
        np.add(s.rows, dy, out=s.fy)
        cv2.remap(origin, s.fx, s.fy, cv2.INTER_NEAREST, dst=out, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        out += _F0  # -0 -> +0, as alpha * (b - a) + a gives
        np.not_equal(out, _F0, out=s.same)
        support = np.flatnonzero(s.same)
        return support if len(support) <= _SPARSE_FRACTION * h * w else None
    hp, wp = s.padded.shape
    p = s.padded
    p[_PAD : _PAD + h, _PAD : _PAD + w] = origin
    _axis_floor(s.cols, dx, wp, s.ax, s.fx)
    _axis_floor(s.rows, dy, hp, s.ay, s.fy)
    # Cells whose 4 corners are all zero come out +0 whatever the alphas: find the others first.
    np.not_equal(p, _F0, out=s.nonzero)
    cv2.dilate(s.nonzero.view(np.uint8), _QUAD, dst=s.quad, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT,
               borderValue=0)
    cv2.remap(s.quad[:-1, :-1], s.fx, s.fy, cv2.INTER_NEAREST, dst=s.touched)  # floors are in range: a copy
    active = np.flatnonzero(s.touched.view(bool))  # 0 or 1: a bool view, several times faster
    if len(active) > _SPARSE_FRACTION * h * w:
        tl, tr, bl, br = s.corners
        for src, dst in ((p[:-1, :-1], tl), (p[:-1, 1:], tr), (p[1:, :-1], bl), (p[1:, 1:], br)):
            cv2.remap(src, s.fx, s.fy, cv2.INTER_NEAREST, dst=dst)
        _lerp(tl, tr, bl, br, _alpha(s.ax, s.fx), _alpha(s.ay, s.fy), out)
        return None
    out.fill(_F0)
    if len(active):
        fx, fy = s.fx.reshape(-1)[active], s.fy.reshape(-1)[active]
        ax, ay = _alpha(s.ax.reshape(-1)[active], fx), _alpha(s.ay.reshape(-1)[active], fy)
        corner = (fy * np.float32(wp) + fx).astype(np.intp)  # exact: below 2**24
        flat = p.reshape(-1)
        tl, tr, bl, br = flat[corner], flat[corner + 1], flat[corner + wp], flat[corner + (wp + 1)]
        out.reshape(-1)[active] = _lerp(tl, tr, bl, br, ax, ay, tl)
    return active


def warp_flow_origin(origin: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Sample `origin` bilinearly at (col + dx, row + dy) for every cell.

    Args:
      origin: float32 [..., H, W] true flow-origin occupancy.
      flow: float32 [..., H, W, 2] predicted backward flow (dx, dy) in pixels.

    Returns:
      float32 [..., H, W], zeros where the sample falls outside the grid.
    """
    origin = np.ascontiguousarray(origin, dtype=np.float32)
    flow = np.ascontiguousarray(flow, dtype=np.float32)
    if flow.shape != origin.shape + (2,):
        raise ValueError(f"flow must have shape {origin.shape + (2,)} for origin {origin.shape}, got {flow.shape}")
    *_, h, w = origin.shape
    out = np.empty(origin.shape, np.float32)
    if out.size == 0:
        return out
    s = warp_scratch(h, w)
    planes, flows, outs = origin.reshape(-1, h, w), flow.reshape(-1, h, w, 2), out.reshape(-1, h, w)
    for i in range(len(planes)):
        cv2.split(flows[i], [s.dx, s.dy])
        warp_plane(planes[i], s.dx, s.dy, outs[i])
    return out
