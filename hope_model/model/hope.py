"""HopeModel: encoders -> per-scale fusion -> BiFPN -> latent -> crop -> spatial-temporal decoder -> heads."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from occflow_data.schema.channels import (
    INPUT_2D_CHANNELS,
    INPUT_3D_FEATURES,
    INPUT_3D_TIME_STEPS,
    PED_CYCLIST_OCCUPANCY,
    ROAD_ALL,
    VEHICLE_OCCUPANCY,
)
from occflow_data.schema.grids import get_grid

from .aggregator import (
    BiFPN,
    CentralCrop,
    MultiScaleLatent,
    ScaleFusion,
    future_target_channels,
    future_targets,
    level_crops,
)
from .config import HopeConfig
from .decoder import FPN3d, ConvLSTMRefiner, PlainHead, SharedHeads
from .encoders import RegNetEncoder, Sparse3DEncoder, SwinEncoder


def basic_input_mask() -> torch.Tensor:
    """float [98]: 1 on the occupancy and road_all channels kept when enriched inputs are off, else 0."""
    m = torch.zeros(len(INPUT_2D_CHANNELS))
    m[VEHICLE_OCCUPANCY] = 1
    m[PED_CYCLIST_OCCUPANCY] = 1
    m[ROAD_ALL] = 1
    return m


class HopeModel(nn.Module):
    """HOPE (report §2): forward(batch) -> dict of

    - observed_occupancy_logits, occluded_occupancy_logits: float [B, K, 256, 256], K = cfg.num_waypoints (the
      dataset's: 8 for WOMD, 6 for Argoverse 2)
    - flow: float [B, K, 256, 256, 2], backward (dx, dy) in output pixels
    - kl: float scalar, KL(future || present) of the latent variables (0 without latent or ground truth)

    batch: input_2d float [B, 98, H, W]; with use_3d, input_3d_coords int [N, 4] (batch, t, row, col) and
    input_3d_feats float [N, 6]; in training with latent, gt_vehicles_{observed,occluded}_occupancy and
    gt_vehicles_flow.
    """

    def __init__(self, cfg: HopeConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.grid = grid = get_grid(cfg.grid)
        in_chans = len(INPUT_2D_CHANNELS)
        self.register_buffer("input_mask", basic_input_mask().view(1, -1, 1, 1), persistent=False)
        self.regnet = RegNetEncoder(cfg.regnet, in_chans, cfg.regnet_pretrained_file, **cfg.regnet_arch())
        encoders = [self.regnet]
        self.swin = self.sparse3d = None
        if cfg.use_swin:
            self.swin = SwinEncoder(
                cfg.swin,
                in_chans,
                grid.input_size,
                cfg.swin_patch_size,
                cfg.swin_window_size,
                cfg.swin_embed_dim,
                cfg.swin_depths,
                cfg.swin_num_heads,
                cfg.swin_pretrained_file,
                cfg.swin_pretrained_sha256,
            )
            encoders.append(self.swin)
        if cfg.use_3d:
            shape = (INPUT_3D_TIME_STEPS, grid.input_size, grid.input_size)
            self.sparse3d = Sparse3DEncoder(len(INPUT_3D_FEATURES), cfg.sparse_channels, shape, cfg.sparse_backend)
            encoders.append(self.sparse3d)
        self.fusion = ScaleFusion([e.channels() for e in encoders], [e.reduction() for e in encoders], cfg.fpn_channels)
        reductions = self.fusion.reductions  # strides of P1..P6
        self.bifpn = BiFPN(cfg.fpn_channels, len(reductions), cfg.bifpn_layers)
        self.latent = None
        if cfg.latent:
            self.latent = MultiScaleLatent(
                cfg.fpn_channels,
                len(reductions),
                cfg.latent_channels,
                cfg.latent_global_channels,
                future_target_channels(cfg.num_waypoints),
                cfg.latent_sample,
                level_crops(grid, reductions),  # the KL over the 80 m output region only
            )
        self.crop = CentralCrop(grid, reductions)
        if cfg.st_decoder:
            self.fpn3d = FPN3d(
                cfg.fpn_channels,
                cfg.decoder_channels,
                len(reductions) - 1,
                cfg.num_waypoints,
                cfg.decoder_groups,
                cfg.decoder_dilations,
            )
            self.refiner = ConvLSTMRefiner(cfg.decoder_channels, cfg.fpn_channels, cfg.lstm_channels)
            self.heads = SharedHeads(cfg.lstm_channels, cfg.head_channels, cfg.flow_output_scale)
        else:
            self.heads = PlainHead(cfg.fpn_channels, cfg.head_channels, cfg.num_waypoints,
                                   flow_scale=cfg.flow_output_scale)

    def pretrained_weights(self) -> list:
        """What each encoder's pretrained file put in (`pretrained.LoadedWeights`; [] if none given)."""
        return [e.loaded for e in (self.regnet, self.swin) if e is not None and e.loaded is not None]

    def to_channels_last(self) -> HopeModel:
        """Convolution kernels in channels_last (2D) / channels_last_3d (3D) memory format, for GPU convolutions.

        `nn.Module.to(memory_format=...)` refuses models with 5-D weights, so each kernel is converted by its rank.
        """
        formats = {4: torch.channels_last, 5: torch.channels_last_3d}
        for p in self.parameters():
            if p.dim() in formats:
                p.data = p.data.contiguous(memory_format=formats[p.dim()])
        return self

    def encode(self, batch: dict) -> list[torch.Tensor]:
        """The six aggregated maps P1..P6 (before the latent and the crop), [B, C, H/r, W/r] for r = 2..64."""
        x = batch["input_2d"]
        if x.ndim != 4 or x.shape[1:] != (len(INPUT_2D_CHANNELS), self.grid.input_size, self.grid.input_size):
            raise ValueError(
                f"input_2d must be [B, {len(INPUT_2D_CHANNELS)}, {self.grid.input_size}, {self.grid.input_size}] "
                f"for grid {self.grid.name!r}, got {tuple(x.shape)}"
            )
        if not self.cfg.enriched_inputs:
            x = x * self.input_mask
        feats = [self.regnet(x)]
        if self.swin is not None:
            feats.append(self.swin(x))
        if self.sparse3d is not None:
            if "input_3d_coords" not in batch or "input_3d_feats" not in batch:
                raise ValueError("a model with use_3d needs input_3d_coords [N, 4] and input_3d_feats [N, 6]")
            feats.append(self.sparse3d(batch["input_3d_coords"], batch["input_3d_feats"].float(), x.shape[0]))
        return self.bifpn(self.fusion(feats))

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        ps = self.encode(batch)
        if self.latent is not None:
            ps, kl = self.latent(ps, future_targets(batch, self.grid, self.cfg.latent_flow_scale))
        else:
            kl = ps[0].new_zeros(())
        ps = self.crop(ps)  # P1 is [B, C, 128 s, 128 s]: 256x256 on the paper grid, 128x128 on the challenge grid
        if self.cfg.st_decoder:
            coarse = self.fpn3d(ps[1:])  # [B, D, K, h2, w2]
            coarse = F.interpolate(coarse, size=(coarse.shape[2], *ps[0].shape[-2:]), mode="nearest")
            out = self.heads(self.refiner(coarse, ps[0]))  # ConvLSTM: [B, D, K, h1, w1] -> [B, hidden, K, h1, w1]
        else:
            out = self.heads(ps[0])
        out["kl"] = kl
        return out
