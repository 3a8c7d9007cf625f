"""Weight layouts of 3D sparse convolutions: spconv 2.x [out, kT, kH, kW, in] (KRSC), torch [out, in, kT, kH, kW]."""

from __future__ import annotations

import torch


def torch_weight_from_spconv(weight: torch.Tensor) -> torch.Tensor:
    """[out, kT, kH, kW, in] (spconv KRSC) -> [out, in, kT, kH, kW] (torch Conv3d)."""
    if weight.ndim != 5:
        raise ValueError(f"expected a 5-d spconv weight [out, kT, kH, kW, in], got shape {tuple(weight.shape)}")
    return weight.permute(0, 4, 1, 2, 3)


def spconv_weight_from_torch(weight: torch.Tensor) -> torch.Tensor:
    """[out, in, kT, kH, kW] (torch Conv3d) -> [out, kT, kH, kW, in] (spconv KRSC)."""
    if weight.ndim != 5:
        raise ValueError(f"expected a 5-d torch weight [out, in, kT, kH, kW], got shape {tuple(weight.shape)}")
    return weight.permute(0, 2, 3, 4, 1).contiguous()
