from __future__ import annotations

import torch

from hope_model.model.encoders import SwinEncoder


def test_patch_2_features_are_nchw_with_a_stride_32_c5():
    enc = SwinEncoder("swinv2_tiny_window16_256", 98, 64, 2, 8, 16, (1, 1, 1, 1), (1, 2, 4, 8))
    assert enc.reduction() == [2, 4, 8, 16, 32]
    assert enc.channels() == [16, 32, 64, 128, 256]
    feats = enc(torch.randn(2, 98, 64, 64))
    assert [tuple(f.shape) for f in feats] == [
        (2, c, 64 // r, 64 // r) for c, r in zip(enc.channels(), enc.reduction())
    ]
    # NHWC -> NCHW, not a reshape: the channel vector of one pixel is the timm token of that pixel
    body = enc.body(torch.ones(1, 98, 64, 64))[0]  # timm's own [1, 32, 32, 16]
    assert torch.allclose(enc(torch.ones(1, 98, 64, 64))[0][0, :, 3, 5], body[0, 3, 5])
