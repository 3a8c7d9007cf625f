"""DenseVolume: a sparse T x H x W voxel grid held densely, with a mask of its active sites."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class DenseVolume:
    """Dense stand-in for a sparse tensor.

    Attributes:
        features: float [B, C, T, H, W]; exactly zero at inactive sites.
        mask: bool [B, 1, T, H, W]; True at active sites.
    """

    features: torch.Tensor
    mask: torch.Tensor

    @property
    def spatial_shape(self) -> tuple[int, int, int]:
        return tuple(self.features.shape[2:])

    @property
    def num_active(self) -> int:
        return int(self.mask.sum())

    def dense(self) -> torch.Tensor:
        """float [B, C, T, H, W], zeros at inactive sites (same as spconv's SparseConvTensor.dense())."""
        return self.features

    def active_features(self) -> torch.Tensor:
        """float [N, C]: features of the active sites in (b, t, row, col) order."""
        return self.features.permute(0, 2, 3, 4, 1)[self.mask[:, 0]]

    def active_indices(self) -> torch.Tensor:
        """int [N, 4]: (b, t, row, col) of the active sites, sorted."""
        return self.mask[:, 0].nonzero()

    def with_active_features(self, feats: torch.Tensor) -> DenseVolume:
        """A volume with the same active sites and new [N, C'] features (in `active_indices()` order)."""
        b, _, t, h, w = self.features.shape
        out = feats.new_zeros(b, t, h, w, feats.shape[1])
        out[self.mask[:, 0]] = feats
        return DenseVolume(out.permute(0, 4, 1, 2, 3), self.mask)


def dense_volume_from_coords(
    coords: torch.Tensor, feats: torch.Tensor, batch_size: int, spatial_shape: tuple[int, int, int]
) -> DenseVolume:
    """Scatter sparse voxels into a DenseVolume.

    Args:
        coords: int [N, 4] (batch, t, row, col), each site at most once.
        feats: float [N, C].
        batch_size: B.
        spatial_shape: (T, H, W).

    Returns:
        DenseVolume with features [B, C, T, H, W] and mask [B, 1, T, H, W].
    """
    if coords.ndim != 2 or coords.shape[1] != 4 or feats.ndim != 2 or feats.shape[0] != coords.shape[0]:
        raise ValueError(
            f"expected coords [N, 4] (batch, t, row, col) and feats [N, C], got {tuple(coords.shape)} and "
            f"{tuple(feats.shape)}"
        )
    t, h, w = spatial_shape
    c = coords.long()
    if c.numel():
        lo, hi = c.min(0).values, c.max(0).values
        bound = torch.tensor([batch_size, t, h, w], device=c.device)
        if (lo < 0).any() or (hi >= bound).any():
            raise ValueError(f"coords out of range: min {lo.tolist()}, max {hi.tolist()}, bounds {bound.tolist()}")
    grid = feats.new_zeros(batch_size, t, h, w, feats.shape[1])
    grid[c[:, 0], c[:, 1], c[:, 2], c[:, 3]] = feats
    mask = torch.zeros(batch_size, 1, t, h, w, dtype=torch.bool, device=feats.device)
    mask[c[:, 0], 0, c[:, 1], c[:, 2], c[:, 3]] = True
    return DenseVolume(grid.permute(0, 4, 1, 2, 3), mask)
