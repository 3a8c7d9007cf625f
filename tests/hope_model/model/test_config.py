from __future__ import annotations

import json

import pytest

from hope_model.model.config import HopeConfig
from hope_model.model.registry import model_config


def test_round_trip_through_json():
    cfg = model_config("3d", "tiny", "challenge", latent=False, decoder_dilations=(1, 3))
    back = HopeConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert back.decoder_dilations == (1, 3) and back.use_3d and not back.use_swin and not back.latent


def test_unknown_fields_and_values_raise():
    with pytest.raises(ValueError, match="unknown HopeConfig keys \\['nope'\\]"):
        HopeConfig().replace(nope=1)
    with pytest.raises(ValueError, match="unknown HopeConfig keys"):
        HopeConfig.from_dict({"focal": True, "bogus": 2})
    with pytest.raises(ValueError, match="unknown variant 'x'"):
        HopeConfig.from_dict({"variant": "x"})
    with pytest.raises(ValueError, match="sparse_backend"):
        HopeConfig(sparse_backend="cuda")
    with pytest.raises(ValueError, match="latent_sample"):
        HopeConfig(latent_sample="posterior")
    with pytest.raises(ValueError, match="divisible by decoder_groups"):
        HopeConfig(decoder_channels=24, decoder_groups=5)


def test_the_variant_is_what_the_encoder_switches_say():
    switches = ((True, False), (False, True), (False, False), (True, True))
    assert [HopeConfig(use_swin=s, use_3d=t).variant for s, t in switches] == ["swin", "3d", "regnet", "swin+3d"]
    assert HopeConfig().variant == "swin" and "variant" not in HopeConfig().to_dict()
    with pytest.raises(TypeError, match="variant"):
        HopeConfig(variant="3d")  # no field: a label beside the switches could contradict them
    with pytest.raises(ValueError, match="unknown HopeConfig keys \\['variant'\\]"):
        HopeConfig().replace(variant="3d")


def test_dicts_that_still_carry_the_variant_load_if_it_agrees_with_the_switches():
    """HopeConfig dicts written when the variant was a field: the key is checked against the switches."""
    three = model_config("3d", "tiny", "challenge")
    old = {**three.to_dict(), "variant": "3d"}
    assert HopeConfig.from_dict(old) == three
    both = {**three.to_dict(), "use_swin": True, "variant": "swin+3d"}
    assert HopeConfig.from_dict(both).variant == "swin+3d"
    with pytest.raises(ValueError, match="says variant 'swin', but its switches use_swin=False, use_3d=True make "
                                         "'3d'"):
        HopeConfig.from_dict({**three.to_dict(), "variant": "swin"})
    with pytest.raises(ValueError, match="unknown variant 'vit'.*one of \\['3d', 'regnet', 'swin', 'swin\\+3d'\\]"):
        HopeConfig.from_dict({**three.to_dict(), "variant": "vit"})


def test_report_defaults():
    cfg = HopeConfig()
    assert (cfg.occ_weight, cfg.flow_weight, cfg.traced_weight, cfg.prob_weight) == (500, 1, 500, 1)
    assert (cfg.observed_weight, cfg.occluded_weight, cfg.traced_ce_weight, cfg.traced_focal_weight) == (1, 1, 1, 1)
    assert cfg.tta_weight == 0.25 and cfg.swin_patch_size == 2 and cfg.swin_window_size == 16
    assert cfg.regnet == "regnetx_320" and cfg.swin == "swinv2_tiny_window16_256"
    # "sample the latent code from the current distribution" in training; the traced loss trains the flow, bounded
    assert cfg.latent_sample == "present" and cfg.traced_flow_gradient is True and cfg.traced_flow_floor == 0.1


def test_regnet_arch_lists_only_the_overridden_fields():
    assert HopeConfig().regnet_arch() == {}
    tiny = model_config("swin", "tiny", "challenge")
    assert tiny.regnet_arch() == dict(depth=4, w0=8, wa=13.6, wm=2.0, group_size=8, stem_width=8)
    assert model_config("swin", "tiny", "challenge", regnet_depth=6).regnet_arch()["depth"] == 6
