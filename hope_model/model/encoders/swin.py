"""SwinV2 encoder with patch size 2: C1..C4 at strides 2..16 from timm, plus a strided conv giving C5 at 32."""

from __future__ import annotations

import timm
import torch
from torch import nn


class SwinEncoder(nn.Module):
    """timm SwinV2 (`features_only`, NHWC features permuted to NCHW) with C5 = conv3x3/2(C4) + BN + GELU.

    C5 has 2 x C4 channels (Swin's own doubling per stage); it is this project's addition, as SwinV2 with patch 2
    stops at stride 16.
    """

    def __init__(
        self,
        name: str,
        in_chans: int,
        img_size: int,
        patch_size: int = 2,
        window_size: int = 16,
        embed_dim: int | None = None,
        depths: tuple[int, ...] | None = None,
        num_heads: tuple[int, ...] | None = None,
        pretrained_file: str | None = None,
        pretrained_sha256: str | None = None,
    ) -> None:
        super().__init__()
        arch = {k: v for k, v in dict(embed_dim=embed_dim, depths=depths, num_heads=num_heads).items() if v is not None}
        kwargs = dict(in_chans=in_chans, img_size=img_size, patch_size=patch_size, window_size=window_size, **arch)
        if pretrained_file is not None:
            from ..pretrained import checked_file_digest

            checked_file_digest(pretrained_file, pretrained_sha256)  # before building anything: a wrong file stops here
        self.body = timm.create_model(name, features_only=True, pretrained=False, **kwargs)
        self.loaded = None  # what a pretrained file put in (hope_model.model.pretrained.LoadedWeights)
        if pretrained_file is not None:  # patch embedding 4 -> patch_size, 3 -> in_chans channels, the rest strict
            from timm.models.swin_transformer_v2 import checkpoint_filter_fn

            from ..pretrained import load_encoder_weights, timm_model_keys

            self.loaded = load_encoder_weights(
                self.body, pretrained_file, encoder="swin", model_keys=timm_model_keys(name, **kwargs),
                in_chans=in_chans, filter_fn=checkpoint_filter_fn, expected_sha256=pretrained_sha256,
                what="swin_pretrained_file",
            )
        self._nhwc = str(getattr(self.body, "output_fmt", "NCHW")).endswith("NHWC")
        c4 = self.body.feature_info.channels()[-1]
        self.c5 = nn.Sequential(
            nn.Conv2d(c4, 2 * c4, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(2 * c4), nn.GELU()
        )

    def channels(self) -> list[int]:
        ch = list(self.body.feature_info.channels())
        return ch + [2 * ch[-1]]

    def reduction(self) -> list[int]:
        red = list(self.body.feature_info.reduction())
        return red + [2 * red[-1]]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        feats = list(self.body(x))
        if self._nhwc:
            feats = [f.permute(0, 3, 1, 2).contiguous() for f in feats]  # [B, h, w, c] -> [B, c, h, w]
        return feats + [self.c5(feats[-1])]
