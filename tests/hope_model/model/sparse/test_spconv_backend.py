from __future__ import annotations

import pytest
import torch

from hope_model.model.sparse import (
    SparseConv3d,
    SubMConv3d,
    dense_volume_from_coords,
    resolve_backend,
    spconv_available,
    spconv_backend,
)


def test_auto_resolves_to_an_available_backend():
    expected = "spconv" if spconv_available() and torch.cuda.is_available() else "dense"
    assert resolve_backend("auto") == expected
    assert resolve_backend("dense") == "dense"
    if not spconv_available():
        with pytest.raises(ValueError, match="spconv is not importable"):
            resolve_backend("spconv")


@pytest.mark.skipif(not (spconv_available() and torch.cuda.is_available()), reason="needs spconv and CUDA")
@torch.no_grad()
def test_emulation_equals_spconv_with_the_same_state_dict():
    dev = torch.device("cuda")
    g = torch.Generator().manual_seed(0)
    shape = (5, 16, 16)
    flat = torch.randperm(5 * 16 * 16, generator=g)[:60].sort().values
    coords = torch.stack([torch.zeros_like(flat), flat // 256, flat // 16 % 16, flat % 16], 1).to(dev)
    feats = torch.randn(60, 3, generator=g).to(dev)
    for emu, ref in (
        (SubMConv3d(3, 4, 3), spconv_backend.subm_conv3d(3, 4, 3)),
        (SparseConv3d(3, 4, 3, (2, 2, 2), 1), spconv_backend.sparse_conv3d(3, 4, 3, (2, 2, 2), 1)),
    ):
        emu, ref = emu.to(dev), ref.to(dev)
        ref.load_state_dict(emu.state_dict())
        got = emu(dense_volume_from_coords(coords, feats, 1, shape)).dense()
        want = ref(spconv_backend.from_coords(coords, feats, 1, shape)).dense()
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)
