from __future__ import annotations

import math

import numpy as np
import torch

from hope_model.training.warp import warp_bilinear


def _reference(image: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Naive bilinear sample at (c + dx, r + dy), integer pixel centres, zeros outside."""
    h, w = image.shape
    out = np.zeros_like(image)
    for r in range(h):
        for c in range(w):
            x, y = c + flow[r, c, 0], r + flow[r, c, 1]
            x0, y0 = math.floor(x), math.floor(y)
            acc = 0.0
            for yy, wy in ((y0, 1 - (y - y0)), (y0 + 1, y - y0)):
                for xx, wx in ((x0, 1 - (x - x0)), (x0 + 1, x - x0)):
                    if 0 <= yy < h and 0 <= xx < w:
                        acc += wy * wx * image[yy, xx]
            out[r, c] = acc
    return out


def test_matches_naive_reference():
    rng = np.random.default_rng(0)
    image = rng.random((7, 9)).astype(np.float32)
    flow = (rng.standard_normal((7, 9, 2)) * 3).astype(np.float32)
    got = warp_bilinear(torch.from_numpy(image), torch.from_numpy(flow)).numpy()
    np.testing.assert_allclose(got, _reference(image, flow), atol=1e-5)


def test_border_convention_and_integer_shift():
    image = torch.zeros(2, 4, 5)
    image[:, 2, 0] = 1.0
    flow = torch.zeros(2, 4, 5, 2)
    flow[:, 2, 0, 0] = -0.5  # col -0.5 reads 0.5 * O[row, 0]
    flow[:, 1, 3] = torch.tensor([-3.0, 1.0])  # integer shift: exactly O[2, 0]
    flow[:, 0, 4, 0] = 1.0  # beyond the right border: 0
    w = warp_bilinear(image, flow)
    assert w[0, 2, 0] == 0.5 and w[1, 1, 3] == 1.0 and w[0, 0, 4] == 0.0
    assert w.sum() == 2 * 1.5


def test_gradient_flows_to_flow():
    image = torch.arange(20.0).view(4, 5)
    flow = torch.full((4, 5, 2), 0.25, requires_grad=True)
    warp_bilinear(image, flow)[1:3, 1:3].sum().backward()
    # d/dx of a bilinear sample of a ramp image = ramp slope along cols (1) and rows (5)
    np.testing.assert_allclose(flow.grad[1:3, 1:3].numpy(), np.broadcast_to([1.0, 5.0], (2, 2, 2)), atol=1e-5)
