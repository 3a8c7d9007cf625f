"""A ConvLSTM cell (Shi et al. 2015) and the refinement layer that unrolls it over the waypoints."""

from __future__ import annotations

import torch
from torch import nn


class ConvLSTMCell(nn.Module):
    """i, f, o, g = split(conv3x3([x, h])); c' = f c + i g; h' = o tanh(c') (sigmoid on i, f, o; tanh on g)."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.hidden_channels = hidden_channels
        self.gates = nn.Conv2d(
            in_channels + hidden_channels, 4 * hidden_channels, kernel_size, padding=kernel_size // 2
        )

    def forward(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        i, f, o, g = self.gates(torch.cat([x, h], 1)).chunk(4, 1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c


class ConvLSTMRefiner(nn.Module):
    """One ConvLSTM layer over T steps; P1 (1x1-projected to the hidden width) is its initial hidden and cell state.

    forward(coarse [B, C_in, T, H, W], p1 [B, C_p1, H, W]) -> [B, hidden, T, H, W].
    """

    def __init__(self, in_channels: int, p1_channels: int, hidden_channels: int) -> None:
        super().__init__()
        self.init_h = nn.Conv2d(p1_channels, hidden_channels, 1)
        self.init_c = nn.Conv2d(p1_channels, hidden_channels, 1)
        self.cell = ConvLSTMCell(in_channels, hidden_channels)

    def forward(self, coarse: torch.Tensor, p1: torch.Tensor) -> torch.Tensor:
        h, c = self.init_h(p1), self.init_c(p1)
        outs = []
        for t in range(coarse.shape[2]):
            h, c = self.cell(coarse[:, :, t], h, c)
            outs.append(h)
        return torch.stack(outs, 2)  # T x [B, hidden, H, W] -> [B, hidden, T, H, W]
