"""Loading timm's SwinV2-T ImageNet checkpoint from a local file into the patch-2, 98-channel encoder.

The checkpoint is made here: timm's own `swinv2_tiny_window16_256` (patch 4, 3 channels, as the hub's
`timm/swinv2_tiny_window16_256.ms_in1k` ships it) with random weights, saved as safetensors (the hub's
model.safetensors) and as a torch state dict (pytorch_model.bin). Nothing is downloaded.
"""

from __future__ import annotations

import re
import warnings

import pytest
import timm
import torch
from safetensors.torch import save_file
from timm.layers import resample_patch_embed
from timm.models._manipulate import adapt_input_conv  # what timm.models._builder.load_pretrained calls

from hope_model.encoders import SwinEncoder
from hope_model.pretrained import check_pretrained_file, sha256_file, warn_if_not_pretrained
from hope_model.registry import model_config

NAME = "swinv2_tiny_window16_256"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    src = timm.create_model(NAME, pretrained=False)  # the architecture the hub file is for
    assert src.pretrained_cfg["hf_hub_id"] == "timm/swinv2_tiny_window16_256.ms_in1k"
    assert tuple(src.patch_embed.proj.weight.shape) == (96, 3, 4, 4)
    with torch.no_grad():
        for p in src.parameters():
            p.add_(torch.randn_like(p) * 0.05)  # weights that differ from any fresh init
    state = {k: v.contiguous() for k, v in src.state_dict().items()}
    root = tmp_path_factory.mktemp("swin")
    save_file(state, str(root / "model.safetensors"))
    torch.save(state, root / "pytorch_model.bin")
    return root, state


def _full_name(features_key: str) -> str:
    return re.sub(r"^layers_(\d+)\.", r"layers.\1.", features_key)


@pytest.mark.parametrize("filename", ["model.safetensors", "pytorch_model.bin"])
def test_checkpoint_is_adapted_as_timm_does_and_the_rest_loads_unchanged(checkpoint, filename):
    root, state = checkpoint
    enc = SwinEncoder(NAME, 98, 128, patch_size=2, window_size=16, pretrained_file=str(root / filename))
    body = enc.body.state_dict()
    # patch embedding: 4x4 -> 2x2 by timm's resample_patch_embed (bicubic, antialias), then 3 -> 98 channels
    w = state["patch_embed.proj.weight"]
    expected = adapt_input_conv(
        98, resample_patch_embed(w, [2, 2], interpolation="bicubic", antialias=True), base_chans=3
    )
    assert tuple(body["patch_embed.proj.weight"].shape) == (96, 98, 2, 2)
    torch.testing.assert_close(body["patch_embed.proj.weight"], expected, rtol=0, atol=0)
    # adapt_input_conv repeats the RGB kernel over the 98 channels and scales by 3/98
    resampled = resample_patch_embed(w, [2, 2], interpolation="bicubic", antialias=True)
    torch.testing.assert_close(body["patch_embed.proj.weight"][:, 3:6], resampled * 3 / 98, rtol=1e-6, atol=1e-7)
    checked = 0
    for key, value in body.items():
        if key == "patch_embed.proj.weight" or any(
            b in key for b in ("relative_position_index", "relative_coords_table")
        ):
            continue
        assert torch.equal(value, state[_full_name(key)]), key
        checked += 1
    assert checked == len([k for k in body if "relative_" not in k]) - 1 > 200


def test_a_model_built_with_pretrained_differs_from_random_init_only_by_the_file(checkpoint):
    root, state = checkpoint
    cfg = dict(swin_depths=None, swin_embed_dim=None, swin_num_heads=None)  # SwinV2-T itself inside the tiny preset
    from hope_model import create_model

    torch.manual_seed(1)
    model = create_model("swin", "tiny", "challenge", swin_pretrained_file=str(root / "model.safetensors"),
                         swin_window_size=16, **cfg)
    q = model.swin.body.state_dict()["layers_2.blocks.3.attn.qkv.weight"]
    assert torch.equal(q, state["layers.2.blocks.3.attn.qkv.weight"])


def test_sha256_check_and_a_missing_file(checkpoint, tmp_path):
    root, _ = checkpoint
    path = root / "model.safetensors"
    digest = sha256_file(path)
    import hashlib

    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    assert check_pretrained_file(path, digest.upper()) == path
    with pytest.raises(ValueError, match="SHA-256 is .* expected 0000"):
        check_pretrained_file(path, "0" * 64)
    with pytest.raises(ValueError, match="does not exist; nothing is downloaded"):
        SwinEncoder(NAME, 98, 128, pretrained_file=str(tmp_path / "absent.safetensors"))
    with pytest.raises(ValueError, match="SHA-256"):
        SwinEncoder(NAME, 98, 128, pretrained_file=str(path), pretrained_sha256="f" * 64)


def test_paper_preset_warns_without_the_checkpoint():
    with pytest.warns(UserWarning, match="RANDOM weights.*--pretrained PATH"):
        assert warn_if_not_pretrained(model_config("swin", "paper", "paper"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_if_not_pretrained(model_config("swin", "paper", "paper", swin_pretrained_file="x.safetensors"))
        assert not warn_if_not_pretrained(model_config("3d", "paper", "paper"))  # no SwinV2 in HOPE-3D
        assert not warn_if_not_pretrained(model_config("swin", "tiny", "challenge"))  # tiny is not the report's
