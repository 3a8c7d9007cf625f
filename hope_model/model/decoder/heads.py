"""Heads shared over the waypoints: observed / occluded occupancy logits and (dx, dy) flow, at the output size."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from occflow_data.schema.grids import OUTPUT_SIZE


# Occupancy logits start at the probability of a rare positive (RetinaNet's prior init for focal loss): about 2% of
# cells are occupied, and the metric buckets probabilities at 1/99 steps, so starting at 0.5 everywhere leaves every
# cell in one bucket until the logit biases have moved by several units.
OCCUPANCY_PRIOR = 0.01


def occupancy_prior_bias() -> float:
    """logit(OCCUPANCY_PRIOR), the initial bias of the occupancy logits."""
    return -math.log((1 - OCCUPANCY_PRIOR) / OCCUPANCY_PRIOR)


def _mlp_head(cin: int, hidden: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(hidden, cout, 1))


def _to_outputs(occ: torch.Tensor, flow: torch.Tensor, flow_scale: float = 1.0) -> dict[str, torch.Tensor]:
    """occ [B, K, 2, h, w], flow [B, K, 2, h, w] (times `flow_scale`) -> the output dict at 256 x 256 (bilinear
    when h != 256)."""
    b, k = occ.shape[:2]
    if flow_scale != 1.0:
        flow = flow * flow_scale
    y = torch.cat([occ, flow], 2).flatten(1, 2)  # [B, K*4, h, w]
    if y.shape[-2:] != (OUTPUT_SIZE, OUTPUT_SIZE):
        y = F.interpolate(y, size=(OUTPUT_SIZE, OUTPUT_SIZE), mode="bilinear", align_corners=False)
    y = y.view(b, k, 4, OUTPUT_SIZE, OUTPUT_SIZE)
    return {
        "observed_occupancy_logits": y[:, :, 0],
        "occluded_occupancy_logits": y[:, :, 1],
        "flow": y[:, :, 2:4].permute(0, 1, 3, 4, 2),  # [B, K, 2, H, W] -> [B, K, H, W, 2] (dx, dy)
    }


class SharedHeads(nn.Module):
    """Per-step occupancy (2 logits) and flow (2 px) heads, the same weights at every step.

    forward(x [B, C, K, h, w]) -> {observed_occupancy_logits [B,K,256,256], occluded_..., flow [B,K,256,256,2]}.
    The flow head's output is multiplied by `flow_scale` (px per unit of activation).
    """

    def __init__(self, in_channels: int, hidden: int, flow_scale: float = 1.0) -> None:
        super().__init__()
        self.flow_scale = flow_scale
        self.occupancy = _mlp_head(in_channels, hidden, 2)
        nn.init.constant_(self.occupancy[-1].bias, occupancy_prior_bias())
        self.flow = _mlp_head(in_channels, hidden, 2)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        b, c, k, h, w = x.shape
        steps = x.transpose(1, 2).reshape(b * k, c, h, w)  # [B, C, K, h, w] -> [B*K, C, h, w]
        occ = self.occupancy(steps).view(b, k, 2, h, w)
        flow = self.flow(steps).view(b, k, 2, h, w)
        return _to_outputs(occ, flow, self.flow_scale)


class PlainHead(nn.Module):
    """Table 2's baseline decoder: one head predicting all K = `num_steps` waypoints (the dataset's) at once from P1
    [B, C, h, w]."""

    def __init__(self, in_channels: int, hidden: int, num_steps: int, flow_scale: float = 1.0):
        super().__init__()
        self.num_steps = num_steps
        self.flow_scale = flow_scale
        self.net = _mlp_head(in_channels, hidden, 4 * num_steps)
        with torch.no_grad():
            self.net[-1].bias.view(num_steps, 4)[:, :2] = occupancy_prior_bias()

    def forward(self, p1: torch.Tensor) -> dict[str, torch.Tensor]:
        b, _, h, w = p1.shape
        y = self.net(p1).view(b, self.num_steps, 4, h, w)
        return _to_outputs(y[:, :, :2], y[:, :, 2:], self.flow_scale)
