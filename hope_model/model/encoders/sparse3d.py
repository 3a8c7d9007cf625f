"""The 5-stage spatial-temporal sparse 3D encoder on the T x H x W x 6 voxel input (report Fig. 3)."""

from __future__ import annotations

import torch
from torch import nn

from ..sparse import sparse_ops

T_STRIDED_STAGES = (1, 3)  # 0-based: the report's stages 2 and 4 also halve T


def _conv_out(size: int, stride: int) -> int:
    return (size + 2 * 1 - 3) // stride + 1  # kernel 3, padding 1


class Sparse3DEncoder(nn.Module):
    """Stem S, then 5 stages of [C or C_T (strided sparse conv), S, S]; each stage output has T folded into channels.

    Stage i halves H and W (strides 2..32); stages 2 and 4 also halve T (11 -> 6 -> 3). Output i is float
    [B, channels[i] * T_i, H / 2^(i+1), W / 2^(i+1)] with channel index c * T_i + t.
    """

    def __init__(
        self, in_feats: int, channels: tuple[int, ...], spatial_shape: tuple[int, int, int], backend: str = "auto"
    ) -> None:
        super().__init__()
        ops = sparse_ops(backend)
        self.backend = ops.name
        self._from_coords = ops.from_coords
        self.spatial_shape = tuple(spatial_shape)
        self.stem = ops.sequential(ops.subm(in_feats, channels[0], 3, False, "stem"), ops.bn(channels[0]), ops.relu())
        stages, times = [], []
        prev, t = channels[0], spatial_shape[0]
        for i, c in enumerate(channels):
            ts = 2 if i in T_STRIDED_STAGES else 1
            t = _conv_out(t, ts)
            times.append(t)
            stages.append(
                ops.sequential(
                    ops.conv(prev, c, 3, (ts, 2, 2), 1, False),
                    ops.bn(c),
                    ops.relu(),
                    ops.subm(c, c, 3, False, f"stage{i}"),
                    ops.bn(c),
                    ops.relu(),
                    ops.subm(c, c, 3, False, f"stage{i}"),
                    ops.bn(c),
                    ops.relu(),
                )
            )
            prev = c
        self.stages = nn.ModuleList(stages)
        self._channels = [c * t for c, t in zip(channels, times)]
        self.stage_times = times

    def channels(self) -> list[int]:
        return list(self._channels)

    def reduction(self) -> list[int]:
        return [2 ** (i + 1) for i in range(len(self.stages))]

    def forward(self, coords: torch.Tensor, feats: torch.Tensor, batch_size: int) -> list[torch.Tensor]:
        """coords int [N, 4] (batch, t, row, col), feats float [N, 6] -> 5 maps [B, c_i * T_i, H_i, W_i]."""
        x = self.stem(self._from_coords(coords, feats, batch_size, self.spatial_shape))
        outs = []
        for stage in self.stages:
            x = stage(x)
            d = x.dense()  # [B, C, T, H, W]
            b, c, t, h, w = d.shape
            outs.append(d.reshape(b, c * t, h, w))  # fold T into channels: [B, C*T, H, W]
        return outs
