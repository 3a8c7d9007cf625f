from __future__ import annotations

import pytest

from hope_model import create_model, list_models, model_config
from hope_model.model.registry import register_model


def test_variants_and_their_encoders():
    assert list_models() == ["3d", "regnet", "swin"]
    alone = model_config("regnet", "tiny", "challenge")
    assert not alone.use_swin and not alone.use_3d and alone.variant == "regnet"
    swin = model_config("swin", "paper", "paper")
    assert swin.use_swin and not swin.use_3d and swin.variant == "swin"
    three = model_config("3d", "tiny", "challenge")
    assert three.use_3d and not three.use_swin and three.regnet == "regnetx_002" and three.grid == "challenge"


def test_each_factory_builds_the_variant_it_is_named_for():
    assert [model_config(name).variant for name in list_models()] == list_models()


def test_overrides_apply_last():
    cfg = model_config("swin", "tiny", "challenge", use_3d=True, fpn_channels=16)
    assert cfg.use_swin and cfg.use_3d and cfg.fpn_channels == 16
    assert cfg.variant == "swin+3d"  # the switches, not the factory's name
    assert model_config("regnet", use_swin=True) == model_config("swin")


@pytest.mark.parametrize(
    "args, message",
    [
        (("vit", "tiny", "challenge"), "unknown model variant 'vit'; choose one of \\['3d', 'regnet', 'swin'\\]"),
        (("swin", "huge", "challenge"), "unknown preset 'huge'"),
        (("swin", "tiny", "moon"), "unknown grid preset 'moon'"),
    ],
)
def test_bad_names_raise(args, message):
    with pytest.raises(ValueError, match=message):
        create_model(*args)


def test_duplicate_registration_raises():
    def hope_swin(preset="paper", grid="paper", **overrides):
        raise AssertionError

    with pytest.raises(ValueError, match="already registered"):
        register_model(hope_swin)
