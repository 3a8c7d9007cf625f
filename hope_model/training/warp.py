"""Differentiable bilinear backward warp with the metric's convention (SPEC §4): pixel centres at integer
coordinates, zeros outside the grid, so a sample at col -0.5 reads 0.5 * image[row, 0]."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def warp_bilinear(image: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """Sample `image` at (col + dx, row + dy) of every pixel.

    Args:
        image: float [..., H, W].
        flow: float [..., H, W, 2], (dx, dy) in pixels, same leading dims as `image`.

    Returns:
        float [..., H, W]: W[r, c] = bilinear(image, x = c + dx[r, c], y = r + dy[r, c]), 0 beyond the border.
    """
    if flow.shape[:-1] != image.shape or flow.shape[-1] != 2:
        raise ValueError(f"flow must be image shape + (2,): image {tuple(image.shape)}, flow {tuple(flow.shape)}")
    *lead, h, w = image.shape
    img = image.reshape(-1, 1, h, w).float()
    fl = flow.reshape(-1, h, w, 2).float()
    rows = torch.arange(h, device=image.device, dtype=torch.float32).view(1, h, 1)
    cols = torch.arange(w, device=image.device, dtype=torch.float32).view(1, 1, w)
    # align_corners=True puts -1 and +1 on the centres of the first and last pixel.
    gx = (cols + fl[..., 0]) * (2.0 / max(w - 1, 1)) - 1.0
    gy = (rows + fl[..., 1]) * (2.0 / max(h - 1, 1)) - 1.0
    out = F.grid_sample(img, torch.stack([gx, gy], -1), mode="bilinear", padding_mode="zeros", align_corners=True)
    return out.view(*lead, h, w)
