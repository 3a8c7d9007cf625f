"""Test-time augmentation of the HOPE report: rotate the scene by π, predict, rotate back, average the flow only.

What "rotate by π" means on these grids. Every input grid is concentric with the output grid (SPEC §2: the input
is the output grid padded by the same margin m on all four sides, so the input raster's centre is the output
grid's centre, output-cell coordinate (127.5, 127.5); the SDC itself sits off-centre at row 192, col 128). A
rotation by π about the raster centre is therefore the flip of both spatial axes, and it maps the output region
onto itself: output cell (r, c) <-> (255 - r, 255 - c). No cropping or shifting is needed and nothing is lost.

The rotated scene is the true rotation: occupancies, z, speed, box sizes and road types are moved as they are;
vector channels (velocity x', y' and lane direction cos, sin in the SDC frame) change sign; sparse 3D coords move
to (t, H-1-row, W-1-col). The rotated prediction is rotated back the same way: occupancy flipped, flow flipped and
negated (a displacement (dx, dy) becomes (-dx, -dy) under a rotation by π). Then, as in the report, only the flow
is averaged: flow = (1 - w) * flow + w * unrotate(flow_rotated), w = 0.25; occupancy is the original prediction's.
"""

from __future__ import annotations

import torch
from torch import nn

from occflow_data.schema.channels import LANE_DIR_COS, LANE_DIR_SIN, VELOCITY_X, VELOCITY_Y

TTA_FLOW_WEIGHT = 0.25
# input_2d channels that are SDC-frame vector components and change sign under a rotation by π.
_NEGATED_CHANNELS = list(range(VELOCITY_X.start, VELOCITY_X.stop)) + list(range(VELOCITY_Y.start, VELOCITY_Y.stop))
_NEGATED_CHANNELS += [LANE_DIR_COS, LANE_DIR_SIN]


def rotate_grid(x: torch.Tensor, row_dim: int = -2) -> torch.Tensor:
    """Rotate rasters by π about the grid centre: flip the row axis `row_dim` and the column axis after it."""
    row_dim = row_dim % x.dim()
    return torch.flip(x, dims=(row_dim, row_dim + 1))


def rotate_flow(flow: torch.Tensor) -> torch.Tensor:
    """Rotate a flow field [B, K, H, W, 2] by π: move the vectors to the rotated cells and negate them."""
    return -rotate_grid(flow, row_dim=2)


def rotate_input_2d(x: torch.Tensor) -> torch.Tensor:
    """Rotate the 98-channel input [B, 98, H, W] by π (vector channels negated)."""
    out = rotate_grid(x)
    sign = torch.ones(x.shape[1], dtype=x.dtype, device=x.device)
    sign[_NEGATED_CHANNELS] = -1
    return out * sign.view(1, -1, 1, 1)


def rotate_sparse_coords(coords: torch.Tensor, feats: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotate sparse voxels (batch, t, row, col) [N, 4] on a size x size grid by π; re-sorted by (b, t, row, col)."""
    out = coords.clone()
    out[:, 2] = size - 1 - coords[:, 2]
    out[:, 3] = size - 1 - coords[:, 3]
    s = size
    key = ((out[:, 0].long() * 64 + out[:, 1].long()) * s + out[:, 2].long()) * s + out[:, 3].long()
    order = torch.argsort(key)
    return out[order], feats[order]


def rotate_batch(batch: dict, input_size: int) -> dict:
    """The batch of the scenes rotated by π (inputs and, where present, ground truth)."""
    out = dict(batch)
    if "input_2d" in batch:
        out["input_2d"] = rotate_input_2d(batch["input_2d"])
    if "input_3d_coords" in batch:
        out["input_3d_coords"], out["input_3d_feats"] = rotate_sparse_coords(
            batch["input_3d_coords"], batch["input_3d_feats"], input_size
        )
    for k, v in batch.items():
        if k.startswith("gt_") and torch.is_tensor(v):
            out[k] = rotate_flow(v) if k.endswith("_flow") else rotate_grid(v, row_dim=2)
    return out


def probabilities(outputs: dict) -> dict[str, torch.Tensor]:
    """Logits -> predictions: observed/occluded occupancy [B, K, H, W] in [0, 1], flow [B, K, H, W, 2]."""
    return {
        "observed_occupancy": torch.sigmoid(outputs["observed_occupancy_logits"].float()),
        "occluded_occupancy": torch.sigmoid(outputs["occluded_occupancy_logits"].float()),
        "flow": outputs["flow"].float(),
    }


def combine_tta(pred: dict, pred_rotated: dict, weight: float = TTA_FLOW_WEIGHT) -> dict[str, torch.Tensor]:
    """Occupancy of `pred`; flow (1 - weight) * pred flow + weight * the rotated prediction's flow rotated back."""
    out = dict(pred)
    out["flow"] = (1.0 - weight) * pred["flow"] + weight * rotate_flow(pred_rotated["flow"])
    return out


@torch.no_grad()
def predict(model: nn.Module, batch: dict, *, tta: bool, input_size: int, weight: float = TTA_FLOW_WEIGHT) -> dict:
    """Predictions of `model` (in eval mode) for `batch`, with test-time augmentation if `tta`."""
    pred = probabilities(model(batch))
    if not tta:
        return pred
    return combine_tta(pred, probabilities(model(rotate_batch(batch, input_size))), weight)
