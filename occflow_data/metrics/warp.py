"""Flow-grounded warping of the true flow-origin occupancy by a predicted flow (SPEC §4).

The arithmetic of `_flow_warp` in waymo-open-dataset-tf-2-11-0==1.6.1 `occupancy_flow_metrics.py`, which calls
`tensorflow_graphics.image.transformer.sample(..., pixel_type=INTEGER)` and, through it,
`tensorflow_addons.image.interpolate_bilinear(indexing="xy")`, in float32 and in the same order:
the sample point of cell (row, col) is x = ((col + dx) + 1) + 1, y = ((row + dy) + 1) + 1 in an origin grid padded
twice by one zero cell a side; floor(x) is clamped to [0, W + 2] (W + 4 padded cells), alpha = x - floor clamped to
[0, 1], and the value is alpha_y * (bottom - top) + top with top = alpha_x * (tr - tl) + tl (bottom likewise).
Net effect: bilinear sampling with pixel centres at integer coordinates and zeros everywhere outside the grid.
"""

from __future__ import annotations

import numpy as np

_PAD = 2  # one zero border from the metric code, one from tensorflow_graphics' BorderType.ZERO


def _axis_query(index: np.ndarray, offset: np.ndarray, size_padded: int) -> tuple[np.ndarray, np.ndarray]:
    """Clamped integer floor and clamped float32 alpha of the padded sample coordinate along one axis."""
    q = index + offset
    q += np.float32(1.0)  # two separate float32 additions, as the reference does
    q += np.float32(1.0)
    floor = np.floor(q)
    np.clip(floor, np.float32(0.0), np.float32(size_padded - 2), out=floor)
    q -= floor
    np.clip(q, np.float32(0.0), np.float32(1.0), out=q)
    return floor.astype(np.intp), q


def warp_flow_origin(origin: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Sample `origin` bilinearly at (col + dx, row + dy) for every cell.

    Args:
      origin: float32 [..., H, W] true flow-origin occupancy.
      flow: float32 [..., H, W, 2] predicted backward flow (dx, dy) in pixels.

    Returns:
      float32 [..., H, W], zeros where the sample falls outside the grid.
    """
    origin = np.asarray(origin, dtype=np.float32)
    flow = np.asarray(flow, dtype=np.float32)
    if flow.shape != origin.shape + (2,):
        raise ValueError(f"flow must have shape {origin.shape + (2,)} for origin {origin.shape}, got {flow.shape}")
    *lead, h, w = origin.shape
    n = int(np.prod(lead, dtype=np.int64))
    hp, wp = h + 2 * _PAD, w + 2 * _PAD
    padded = np.zeros((n, hp, wp), np.float32)
    padded[:, _PAD : _PAD + h, _PAD : _PAD + w] = origin.reshape(n, h, w)
    # The 4 corners of every possible top-left cell, as one 16-byte item, so that one gather fetches all 4.
    corners = np.empty((n, hp - 1, wp - 1, 4), np.float32)
    corners[..., 0], corners[..., 1] = padded[:, :-1, :-1], padded[:, :-1, 1:]
    corners[..., 2], corners[..., 3] = padded[:, 1:, :-1], padded[:, 1:, 1:]
    corners = corners.view(np.complex128).reshape(-1)

    flow = flow.reshape(n, h, w, 2)
    cols = np.arange(w, dtype=np.float32)[None, None, :]
    rows = np.arange(h, dtype=np.float32)[None, :, None]
    x0, ax = _axis_query(cols, flow[..., 0], wp)
    y0, ay = _axis_query(rows, flow[..., 1], hp)
    y0 *= wp - 1
    y0 += x0
    y0 += (np.arange(n, dtype=np.intp) * ((hp - 1) * (wp - 1)))[:, None, None]
    quad = corners.take(y0).view(np.float32).reshape(n, h, w, 4)
    tl, tr, bl, br = quad[..., 0], quad[..., 1], quad[..., 2], quad[..., 3]
    top = ax * (tr - tl) + tl
    bottom = ax * (br - bl) + bl
    bottom -= top
    bottom *= ay
    bottom += top
    return bottom.reshape(origin.shape)
