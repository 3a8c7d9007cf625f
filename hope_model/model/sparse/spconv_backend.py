"""The spconv-backed twin of the dense emulation, used on GPU when `spconv` is importable."""

from __future__ import annotations

import importlib.util

import torch
from torch import nn


def spconv_available() -> bool:
    """True when `spconv.pytorch` can be imported."""
    try:
        return importlib.util.find_spec("spconv") is not None and importlib.util.find_spec("spconv.pytorch") is not None
    except (ImportError, ValueError):
        return False


def _spconv():
    import spconv.pytorch as spconv  # optional dependency, imported lazily

    return spconv


def subm_conv3d(in_channels: int, out_channels: int, kernel_size=3, bias: bool = True, indice_key: str | None = None):
    """spconv.SubMConv3d with the emulation's arguments."""
    return _spconv().SubMConv3d(in_channels, out_channels, kernel_size, bias=bias, indice_key=indice_key)


def sparse_conv3d(in_channels: int, out_channels: int, kernel_size=3, stride=1, padding=0, bias: bool = True):
    """spconv.SparseConv3d with the emulation's arguments."""
    return _spconv().SparseConv3d(in_channels, out_channels, kernel_size, stride=stride, padding=padding, bias=bias)


def batch_norm(channels: int) -> nn.Module:
    """BatchNorm1d on the [N, C] features, as spconv networks use it."""
    return nn.BatchNorm1d(channels)


def sequential(*layers: nn.Module) -> nn.Module:
    """spconv.SparseSequential of the layers."""
    return _spconv().SparseSequential(*layers)


def from_coords(coords: torch.Tensor, feats: torch.Tensor, batch_size: int, spatial_shape: tuple[int, int, int]):
    """spconv.SparseConvTensor of voxels coords int [N, 4] (batch, t, row, col) and feats [N, C]."""
    return _spconv().SparseConvTensor(feats, coords.int().contiguous(), list(spatial_shape), batch_size)
