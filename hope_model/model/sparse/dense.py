"""Dense masked emulation of spconv's SubMConv3d, SparseConv3d and sparse batch norm, with spconv's weight layout.

Each layer computes the same function as its spconv twin on the active sites and keeps inactive sites exactly zero,
so a state dict moves between the two unchanged (weights are stored [out, kT, kH, kW, in], spconv 2.x KRSC).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .layout import spconv_weight_from_torch, torch_weight_from_spconv
from .volume import DenseVolume


def _triple(v: int | tuple[int, int, int]) -> tuple[int, int, int]:
    return (v, v, v) if isinstance(v, int) else tuple(v)


class _SparseConvBase(nn.Module):
    def __init__(self, in_channels: int, out_channels: int, kernel_size, bias: bool) -> None:
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.kernel_size = _triple(kernel_size)
        w = torch.empty(out_channels, in_channels, *self.kernel_size)
        nn.init.kaiming_uniform_(w, a=math.sqrt(5))
        self.weight = nn.Parameter(spconv_weight_from_torch(w))  # [out, kT, kH, kW, in]
        if bias:
            fan_in = in_channels * math.prod(self.kernel_size)
            self.bias = nn.Parameter(torch.empty(out_channels).uniform_(-1 / math.sqrt(fan_in), 1 / math.sqrt(fan_in)))
        else:
            self.register_parameter("bias", None)

    def _conv(self, x: torch.Tensor, stride, padding) -> torch.Tensor:
        return F.conv3d(x, torch_weight_from_spconv(self.weight), None, stride, padding)

    def _add_bias(self, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if self.bias is not None:
            y = y + self.bias.view(1, -1, 1, 1, 1)
        return y * mask


class SubMConv3d(_SparseConvBase):
    """Submanifold sparse conv: output only at the active input sites, summing over active neighbours (odd kernels)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size=3, bias: bool = True) -> None:
        super().__init__(in_channels, out_channels, kernel_size, bias)
        if any(k % 2 == 0 for k in self.kernel_size):
            raise ValueError(f"submanifold conv needs odd kernel sizes, got {self.kernel_size}")

    def forward(self, x: DenseVolume) -> DenseVolume:
        padding = tuple(k // 2 for k in self.kernel_size)
        y = self._conv(x.features, 1, padding)  # inactive inputs are zero, so they add nothing
        return DenseVolume(self._add_bias(y, x.mask), x.mask)


class SparseConv3d(_SparseConvBase):
    """Strided sparse conv: an output site is active where any input in its receptive field is active."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size=3, stride=1, padding=0, bias: bool = True):
        super().__init__(in_channels, out_channels, kernel_size, bias)
        self.stride, self.padding = _triple(stride), _triple(padding)
        if any(2 * p > k for p, k in zip(self.padding, self.kernel_size)):
            raise ValueError(f"padding {self.padding} must be at most half the kernel {self.kernel_size}")

    def forward(self, x: DenseVolume) -> DenseVolume:
        y = self._conv(x.features, self.stride, self.padding)
        mask = F.max_pool3d(x.mask.float(), self.kernel_size, self.stride, self.padding) > 0
        return DenseVolume(self._add_bias(y, mask), mask)


class SparseBatchNorm(nn.BatchNorm1d):
    """BatchNorm1d over the active sites' features only (spconv applies nn.BatchNorm1d to its [N, C] features).

    Computed on the dense volume: inactive sites are zero, so the active sites' sums are the whole volume's sums,
    and no gather / scatter of the active features is needed.
    """

    def forward(self, x: DenseVolume) -> DenseVolume:  # type: ignore[override]
        # In float32 like nn.BatchNorm under autocast: bf16 sums over ~1e5 sites lose the statistics (and the
        # float32 running buffers cannot take a bf16 update).
        feats, mask = x.features.float(), x.mask
        n = int(mask.sum())
        if n == 0:
            return x
        m = mask.to(feats.dtype)  # [B, 1, T, H, W]
        dims = (0, 2, 3, 4)
        if (self.training or self.running_mean is None) and n > 1:
            mean = feats.sum(dims) / n
            var = ((feats - mean.view(1, -1, 1, 1, 1)) * m).square().sum(dims) / n  # biased, as BN normalizes
            if self.training and self.track_running_stats:
                self._update_running_stats(mean.detach(), var.detach(), n)
        else:
            # Eval, or one active site in training (no batch statistics of one site): the running statistics.
            mean, var = self.running_mean, self.running_var
        scale = torch.rsqrt(var + self.eps)
        shift = -mean * scale
        if self.affine:
            scale, shift = scale * self.weight, shift * self.weight + self.bias
        y = torch.addcmul(shift.view(1, -1, 1, 1, 1), feats, scale.view(1, -1, 1, 1, 1)) * m
        return DenseVolume(y, mask)

    @torch.no_grad()
    def _update_running_stats(self, mean: torch.Tensor, var: torch.Tensor, n: int) -> None:
        """nn.BatchNorm1d's update: exponential (or, with momentum None, cumulative) average, unbiased variance."""
        self.num_batches_tracked += 1
        momentum = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
        self.running_mean.lerp_(mean, momentum)
        self.running_var.lerp_(var * (n / (n - 1)), momentum)


class SparseReLU(nn.Module):
    """ReLU of the active features (inactive sites stay zero since relu(0) = 0)."""

    def forward(self, x: DenseVolume) -> DenseVolume:
        return DenseVolume(F.relu(x.features), x.mask)
