"""RegNet encoder on input_2d: C1..C5 at strides 2..32 from timm (`features_only`)."""

from __future__ import annotations

import timm
import torch
from torch import nn

STRIDES = (2, 4, 8, 16, 32)


class RegNetEncoder(nn.Module):
    """timm RegNet (e.g. regnetx_320 = RegNetX-32GF) returning [C1..C5], C_i float [B, c_i, H/2^i, W/2^i].

    `arch` overrides fields of timm's RegNetCfg (depth, w0, wa, wm, group_size, stem_width); they must still give
    four stages, so that the strides are 2..32.
    """

    def __init__(self, name: str, in_chans: int, pretrained_file: str | None = None, **arch) -> None:
        super().__init__()
        if pretrained_file is not None:
            from ..pretrained import checked_file_digest

            checked_file_digest(pretrained_file, what="regnet_pretrained_file")
        try:
            self.body = timm.create_model(
                name, features_only=True, pretrained=False, in_chans=in_chans, out_indices=(0, 1, 2, 3, 4), **arch
            )
        except (AssertionError, IndexError) as e:  # timm asserts on out_indices past the stages it built
            raise ValueError(f"{name} with {arch}: the width rule does not give four stages") from e
        if tuple(self.body.feature_info.reduction()) != STRIDES:
            raise ValueError(f"{name}: feature strides {self.body.feature_info.reduction()} are not {STRIDES}")
        self.loaded = None  # what a pretrained file put in (hope_model.model.pretrained.LoadedWeights)
        if pretrained_file is not None:  # stem 3 -> in_chans channels, the rest by name and shape
            from timm.models.regnet import _filter_fn

            from ..pretrained import load_encoder_weights, timm_model_keys

            self.loaded = load_encoder_weights(
                self.body, pretrained_file, encoder="regnet",
                model_keys=timm_model_keys(name, in_chans=in_chans, **arch), in_chans=in_chans,
                filter_fn=lambda state, _model: _filter_fn(state), what="regnet_pretrained_file",
            )

    def channels(self) -> list[int]:
        return list(self.body.feature_info.channels())

    def reduction(self) -> list[int]:
        return list(self.body.feature_info.reduction())

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        return list(self.body(x))
