from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from hope_model.model.sparse import (
    SubMConv3d,
    dense_volume_from_coords,
    spconv_weight_from_torch,
    torch_weight_from_spconv,
)


def test_round_trip_and_axes():
    w = torch.randn(4, 3, 3, 2, 5)  # spconv KRSC: [out, kT, kH, kW, in]
    t = torch_weight_from_spconv(w)
    assert t.shape == (4, 5, 3, 3, 2)
    assert t[1, 4, 2, 0, 1] == w[1, 2, 0, 1, 4]
    assert torch.equal(spconv_weight_from_torch(t), w)
    with pytest.raises(ValueError, match="5-d"):
        torch_weight_from_spconv(torch.randn(3, 3))


@torch.no_grad()
def test_torch_conv3d_weights_transfer_to_the_emulation():
    g = torch.Generator().manual_seed(0)
    conv = torch.nn.Conv3d(2, 3, 3, padding=1)
    sub = SubMConv3d(2, 3, 3)
    sub.weight.copy_(spconv_weight_from_torch(conv.weight))
    sub.bias.copy_(conv.bias)
    coords = torch.tensor([[0, 0, 1, 1], [0, 1, 1, 2], [0, 2, 3, 3], [0, 1, 2, 2]])
    vol = dense_volume_from_coords(coords, torch.randn(4, 2, generator=g), 1, (3, 4, 4))
    expected = conv(vol.features) * vol.mask  # dense conv of zero-filled input, read at the active sites
    torch.testing.assert_close(sub(vol).features, expected)
    # Two convolution calls on differently laid-out weights may take different kernels: equal within rounding.
    torch.testing.assert_close(
        F.conv3d(vol.features, torch_weight_from_spconv(sub.weight), sub.bias, padding=1) * vol.mask, sub(vol).features
    )
