"""Multi-scale latent Gaussians (FIERY-style present / future distributions), per pixel at each scale and global.

Present distributions come from the features alone, future ones from the features plus the downsampled ground-truth
future (observed and occluded occupancy, flow). Training samples the present distribution (report: "During training,
we sample the latent code from the current distribution ... and take the mean of the distribution during inference"),
or with sample_from="future" the future one (FIERY); otherwise the present mean is used. The KL(future || present)
term sums over latent channels, averages over batch and the pixels of the output region (the 80 m the loss and the
metrics see: `crops`, the central 2/3 of the paper grid, everything on the challenge grid), then averages the
per-scale terms and the global term equally (report eq. (kl) with lambda_n = 1).

With present sampling nothing downstream reads a future sample, so the future branch (its heads and the
ground-truth encoding) is trained by the KL alone: it learns to be a posterior the present distribution is pulled
towards, and the decoder only ever sees present samples (and the present mean at inference).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from occflow_data.schema.grids import GridPreset
from occflow_data.schema.sample import gt_key

from ..amp import float32_outside_autocast
from .scale_fusion import conv_bn_act

LOG_SIGMA_RANGE = (-5.0, 5.0)
FUTURE_KEYS = ("observed_occupancy", "occluded_occupancy", "flow")


def future_target_channels(num_waypoints: int) -> int:
    """Channels of `future_targets`: observed + occluded occupancy + (dx, dy) flow per waypoint."""
    return 4 * num_waypoints


def future_targets(batch: dict, grid: GridPreset, flow_scale: float) -> torch.Tensor | None:
    """Ground-truth future in input-grid output cells: float [B, 4K, 256 + 2m, 256 + 2m], zero in the margin.

    Channels: K observed occupancy, K occluded occupancy, then K x (dx, dy) flow times `flow_scale`.
    Returns None when the batch carries no vehicle ground truth.
    """
    keys = [gt_key("vehicles", k) for k in FUTURE_KEYS]
    if not all(k in batch for k in keys):
        return None
    obs, occ, flow = (batch[k].float() for k in keys)
    b, k, h, w = obs.shape
    flow = flow.permute(0, 1, 4, 2, 3).reshape(b, 2 * k, h, w) * flow_scale  # [B,K,H,W,2] -> [B,2K,H,W]
    y = torch.cat([obs, occ, flow], 1)
    m = grid.margin
    return F.pad(y, (m, m, m, m)) if m else y


def downsampled_targets(targets: torch.Tensor, sizes: list[tuple[int, int]]) -> list[torch.Tensor]:
    """Area averages of `targets` [B, C, H, W] at each size (finest first), each level pooled from the one before.

    Equal to F.interpolate(mode="area") when every size divides the previous one (the FPN strides), up to rounding;
    pooling from the previous level reads each full-size cell once instead of once per level.
    """
    out, prev = [], targets
    for size in sizes:
        h, w = prev.shape[-2:]
        if h % size[0] or w % size[1]:
            prev = F.interpolate(prev, size=size, mode="area")
        elif (h, w) != tuple(size):
            prev = F.avg_pool2d(prev, (h // size[0], w // size[1]))
        out.append(prev)
    return out


def gaussian_kl(mu_q: torch.Tensor, log_sigma_q: torch.Tensor, mu_p: torch.Tensor, log_sigma_p: torch.Tensor):
    """Elementwise KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2))."""
    var_q, var_p = torch.exp(2 * log_sigma_q), torch.exp(2 * log_sigma_p)
    return log_sigma_p - log_sigma_q + (var_q + (mu_q - mu_p) ** 2) / (2 * var_p) - 0.5


@float32_outside_autocast
def kl_term(mu_q: torch.Tensor, log_sigma_q: torch.Tensor, mu_p: torch.Tensor, log_sigma_p: torch.Tensor,
            crop: tuple[int, int] | None = None) -> torch.Tensor:
    """KL(q || p) summed over the latent channels (dim 1), averaged over the rest: a scalar loss term (float32,
    autocast off, like every loss).

    Per-pixel maps [B, C, H, W] are averaged over the rows/cols [start, stop) of `crop` only; vectors [B, C] over B.
    """
    kl = gaussian_kl(mu_q, log_sigma_q, mu_p, log_sigma_p).sum(1)
    if crop is not None:
        a, b = crop
        kl = kl[:, a:b, a:b]
    return kl.mean()


@float32_outside_autocast
def mean_of_terms(terms: list[torch.Tensor]) -> torch.Tensor:
    """The equal-weight mean of the per-scale and global KL terms (report eq. (kl), lambda_n = 1)."""
    return torch.stack(terms).mean()


def _split(params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mu, log_sigma = params.chunk(2, dim=1)
    return mu, log_sigma.clamp(*LOG_SIGMA_RANGE)


def _zero_init(layer: nn.Module) -> nn.Module:
    """Zero weight and bias: every distribution starts as N(0, 1), so the KL starts at 0 instead of ~1e3."""
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


def _head(cin: int, hidden: int, cout: int) -> nn.Sequential:
    return nn.Sequential(conv_bn_act(cin, hidden, 3), _zero_init(nn.Conv2d(hidden, cout, 1)))


def _global_head(channels: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(channels, channels), nn.SiLU(), _zero_init(nn.Linear(channels, cout)))


SAMPLE_FROM = ("present", "future")


class MultiScaleLatent(nn.Module):
    """Fuse latent samples into L maps [B, C, H_l, W_l] (finest first): returns (P_1..P_L, kl scalar).

    `crops` (one (start, stop) per level, `aggregator.level_crops`) restricts the per-pixel KL to the output region.

    `sample_from` picks the distribution sampled in training. "future" (FIERY) lets the decoder read the ground truth
    through the per-pixel future latents, which a KL of weight 1 (against occupancy 500) barely prices: the tiny
    overfit reached observed AUC 0.98 with the future mean but 0.88 with the present mean that inference uses
    (250 steps).
    "present" trains the decoder on what inference gives it; the KL still pulls the present toward the future.
    """

    def __init__(
        self,
        channels: int,
        num_levels: int,
        latent_channels: int,
        global_channels: int,
        target_channels: int,
        sample_from: str = "present",
        crops: list[tuple[int, int]] | None = None,
    ):
        super().__init__()
        if sample_from not in SAMPLE_FROM:
            raise ValueError(f"unknown sample_from {sample_from!r}; choose one of {SAMPLE_FROM}")
        if crops is not None and len(crops) != num_levels:
            raise ValueError(f"crops needs one (start, stop) per level: {num_levels} levels, {len(crops)} crops")
        self.sample_from = sample_from
        self.crops = None if crops is None else [tuple(c) for c in crops]  # rows/cols [start, stop) per level
        lc, gc = latent_channels, global_channels
        self.present = nn.ModuleList(_head(channels, channels, 2 * lc) for _ in range(num_levels))
        self.future = nn.ModuleList(_head(channels + target_channels, channels, 2 * lc) for _ in range(num_levels))
        self.present_global_conv = conv_bn_act(channels, channels, 3)
        self.present_global = _global_head(channels, 2 * gc)
        self.future_global_conv = conv_bn_act(channels + target_channels, channels, 3)
        self.future_global = _global_head(channels, 2 * gc)
        self.fuse = nn.ModuleList(conv_bn_act(channels + lc + gc, channels) for _ in range(num_levels))
        # Diagnostics only: outside training, use the future (posterior) mean instead of the present one when the
        # targets are given, to measure how much of a fit travels through the latent (benchmarks/overfit.py).
        self.posterior_mean_at_eval = False

    def _latent(self, future: tuple[torch.Tensor, torch.Tensor], present: tuple[torch.Tensor, torch.Tensor]):
        """A sample of the `sample_from` distribution in training, else the present (or posterior) mean."""
        if not self.training:
            return future[0] if self.posterior_mean_at_eval else present[0]
        mu, log_sigma = future if self.sample_from == "future" else present
        return mu + torch.exp(log_sigma) * torch.randn_like(mu)

    def forward(self, xs: list[torch.Tensor], targets: torch.Tensor | None) -> tuple[list[torch.Tensor], torch.Tensor]:
        """xs: L maps [B, C, H_l, W_l]; targets: `future_targets` output or None (then no KL, present mean used)."""
        if self.training and targets is None:
            raise ValueError("training a model with latent=True needs the gt_vehicles_* tensors in the batch")
        ys = downsampled_targets(targets, [x.shape[-2:] for x in xs]) if targets is not None else None
        kls, zs = [], []
        for i, x in enumerate(xs):
            mu_p, ls_p = _split(self.present[i](x))  # [B, lc, H, W] each
            if ys is None:
                zs.append(mu_p)
                continue
            mu_f, ls_f = _split(self.future[i](torch.cat([x, ys[i]], 1)))
            kls.append(kl_term(mu_f, ls_f, mu_p, ls_p, None if self.crops is None else self.crops[i]))
            zs.append(self._latent((mu_f, ls_f), (mu_p, ls_p)))
        top = xs[-1]
        mu_p, ls_p = _split(self.present_global(self.present_global_conv(top).mean((2, 3))))  # [B, gc]
        if ys is None:
            z_g = mu_p
        else:
            mu_f, ls_f = _split(self.future_global(self.future_global_conv(torch.cat([top, ys[-1]], 1)).mean((2, 3))))
            kls.append(kl_term(mu_f, ls_f, mu_p, ls_p))
            z_g = self._latent((mu_f, ls_f), (mu_p, ls_p))
        out = []
        for x, z, fuse in zip(xs, zs, self.fuse):
            g = z_g[:, :, None, None].expand(-1, -1, *x.shape[-2:])  # [B, gc] -> [B, gc, H, W]
            out.append(fuse(torch.cat([x, z, g], 1)))
        kl = mean_of_terms(kls) if kls else xs[0].new_zeros(())
        return out, kl
