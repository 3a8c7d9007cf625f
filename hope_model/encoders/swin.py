"""SwinV2 encoder with patch size 2: C1..C4 at strides 2..16 from timm, plus a strided conv giving C5 at 32."""

from __future__ import annotations

import timm
import torch
from torch import nn

from .regnet import timm_kwargs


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
        if pretrained_file is not None:  # timm adapts it: patch embedding 4 -> patch_size, 3 -> in_chans channels
            from ..pretrained import check_pretrained_file

            pretrained_file = str(check_pretrained_file(pretrained_file, pretrained_sha256))
        arch = {k: v for k, v in dict(embed_dim=embed_dim, depths=depths, num_heads=num_heads).items() if v is not None}
        self.body = timm.create_model(
            name,
            features_only=True,
            in_chans=in_chans,
            img_size=img_size,
            patch_size=patch_size,
            window_size=window_size,
            **arch,
            **timm_kwargs(pretrained_file),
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
