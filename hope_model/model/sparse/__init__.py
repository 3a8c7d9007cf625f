"""Sparse 3D convolutions: a dense masked emulation (anywhere) and spconv (GPU, when importable), same weights."""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable

import torch
from torch import nn

from . import spconv_backend
from .dense import SparseBatchNorm, SparseConv3d, SparseReLU, SubMConv3d
from .layout import spconv_weight_from_torch, torch_weight_from_spconv
from .spconv_backend import spconv_available
from .volume import DenseVolume, dense_volume_from_coords

__all__ = [
    "DenseVolume",
    "SparseBatchNorm",
    "SparseConv3d",
    "SparseOps",
    "SparseReLU",
    "SubMConv3d",
    "dense_volume_from_coords",
    "resolve_backend",
    "sparse_ops",
    "spconv_available",
    "spconv_weight_from_torch",
    "torch_weight_from_spconv",
]


@dataclass(frozen=True)
class SparseOps:
    """Layer constructors of one backend; layers of both backends share parameter names and layouts."""

    name: str
    subm: Callable[..., nn.Module]  # (in, out, kernel_size=3, bias=True, indice_key=None)
    conv: Callable[..., nn.Module]  # (in, out, kernel_size=3, stride=1, padding=0, bias=True)
    bn: Callable[[int], nn.Module]
    relu: Callable[[], nn.Module]
    sequential: Callable[..., nn.Module]
    from_coords: Callable[..., object]  # (coords [N,4], feats [N,C], batch_size, (T,H,W)) -> sparse tensor


def _dense_subm(in_channels, out_channels, kernel_size=3, bias=True, indice_key=None):
    return SubMConv3d(in_channels, out_channels, kernel_size, bias)


DENSE = SparseOps(
    "dense", _dense_subm, SparseConv3d, SparseBatchNorm, SparseReLU, nn.Sequential, dense_volume_from_coords
)


def _spconv_ops() -> SparseOps:
    b = spconv_backend
    return SparseOps("spconv", b.subm_conv3d, b.sparse_conv3d, b.batch_norm, nn.ReLU, b.sequential, b.from_coords)


def resolve_backend(backend: str) -> str:
    """'auto' -> 'spconv' when importable and CUDA is available, else 'dense'; 'spconv' without spconv raises."""
    if backend == "auto":
        return "spconv" if spconv_available() and torch.cuda.is_available() else "dense"
    if backend == "spconv" and not spconv_available():
        raise ValueError("sparse_backend='spconv' but spconv is not importable; use 'dense' or 'auto'")
    if backend not in ("dense", "spconv"):
        raise ValueError(f"unknown sparse backend {backend!r}; choose one of ('auto', 'dense', 'spconv')")
    return backend


def sparse_ops(backend: str) -> SparseOps:
    """The layer constructors of `backend` ('auto', 'dense' or 'spconv')."""
    return _spconv_ops() if resolve_backend(backend) == "spconv" else DENSE
