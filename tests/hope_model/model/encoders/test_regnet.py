from __future__ import annotations

import pytest
import timm
import torch

from hope_model.model.encoders import RegNetEncoder


def test_features_at_strides_2_to_32():
    enc = RegNetEncoder("regnetx_002", 98)
    assert enc.reduction() == [2, 4, 8, 16, 32]
    feats = enc(torch.zeros(1, 98, 64, 64))
    assert [f.shape[1] for f in feats] == enc.channels()
    assert [f.shape[-1] for f in feats] == [32, 16, 8, 4, 2]


def test_pretrained_file_loads_a_local_state_dict(tmp_path):
    torch.manual_seed(0)
    src = timm.create_model("regnetx_002", pretrained=False, in_chans=98)
    path = tmp_path / "regnet.pth"
    torch.save(src.state_dict(), path)
    fresh = RegNetEncoder("regnetx_002", 98)
    loaded = RegNetEncoder("regnetx_002", 98, pretrained_file=str(path))
    w = src.state_dict()["stem.conv.weight"]
    assert torch.equal(loaded.body.state_dict()["stem.conv.weight"], w)
    assert not torch.equal(fresh.body.state_dict()["stem.conv.weight"], w)


def test_width_rule_overrides_and_a_rule_without_four_stages():
    enc = RegNetEncoder("regnetx_002", 98, None, depth=4, w0=8, wa=13.6, wm=2.0, group_size=8, stem_width=8)
    assert enc.channels() == [8, 8, 16, 32, 64] and enc.reduction() == [2, 4, 8, 16, 32]
    assert [len(list(s.children())) for s in (enc.body.s1, enc.body.s2, enc.body.s3, enc.body.s4)] == [1, 1, 1, 1]
    with pytest.raises(ValueError, match="does not give four stages"):
        RegNetEncoder("regnetx_002", 98, None, depth=4, w0=8, wa=8, wm=2.0)
