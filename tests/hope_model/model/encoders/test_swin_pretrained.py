"""Loading timm's SwinV2-T ImageNet checkpoint from a local file into the patch-2, 98-channel encoder.

The checkpoint is made here: timm's own `swinv2_tiny_window16_256` (patch 4, 3 channels, as the hub's
`timm/swinv2_tiny_window16_256.ms_in1k` ships it) with random weights, saved as safetensors (the hub's
model.safetensors) and as a torch state dict (pytorch_model.bin). Nothing is downloaded.
"""

from __future__ import annotations

import json
import re
import warnings

import pytest
import timm
import torch
from safetensors.torch import save_file
from timm.layers import resample_patch_embed
from timm.models._manipulate import adapt_input_conv  # what timm.models._builder.load_pretrained calls

from hope_model.model.encoders import SwinEncoder
from hope_model.model.pretrained import checked_file_digest, sha256_file, warn_if_not_pretrained
from hope_model.model.registry import model_config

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
    assert checked_file_digest(path, digest.upper()) == (path, digest)
    with pytest.raises(ValueError, match="SHA-256 is .* expected 0000"):
        checked_file_digest(path, "0" * 64)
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


# ---- weights that provably loaded: a small SwinV2 of the tiny preset's widths, saved the way the hub saves SwinV2-T

TINY = dict(embed_dim=16, depths=(1, 1, 1, 1), num_heads=(1, 1, 2, 4), window_size=8)  # the tiny preset's SwinV2


def _tiny_file(path, state_edit=None, seed=3):
    torch.manual_seed(seed)
    src = timm.create_model(NAME, pretrained=False, **TINY)  # patch 4, 3 channels, classifier and final norm
    with torch.no_grad():
        for p in src.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    state = {k: v.contiguous() for k, v in src.state_dict().items()}
    if state_edit is not None:
        state = state_edit(state)
    save_file(state, str(path))
    return path


def _tiny_encoder(path, **kw):
    return SwinEncoder(NAME, 98, 256, patch_size=2, pretrained_file=str(path), **TINY, **kw)


def test_loading_reports_the_file_hash_and_what_changed(tmp_path):
    path = _tiny_file(tmp_path / "swin.safetensors")
    enc = _tiny_encoder(path)
    w = enc.loaded
    assert w.encoder == "swin" and w.sha256 == sha256_file(path) and w.file == str(path)
    assert w.adapted == ("patch_embed.proj.weight",)
    assert set(w.not_used) == {"head.fc.weight", "head.fc.bias", "norm.weight", "norm.bias"}
    assert w.tensors_loaded == len([k for k in enc.body.state_dict() if "relative_" not in k])
    assert w.tensors_compared == w.tensors_changed == w.tensors_loaded  # every tensor moved off the random init
    assert "differ from a fresh random init" in w.summary() and w.sha256 in w.summary()


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: {f"backbone.{k}": v for k, v in s.items()},
         r"not a checkpoint of this swin encoder: 81 of the encoder's keys are missing \(layers\.0\..* and 77 more\); "
         r"85 keys are not the encoder's \(backbone\..*; every unexpected key starts with 'backbone.': strip it$"),
        (lambda s: {k: v for k, v in s.items() if k != "layers.2.blocks.0.mlp.fc1.weight"},
         r"1 of the encoder's keys are missing \(layers\.2\.blocks\.0\.mlp\.fc1\.weight\)$"),
        (lambda s: {**s, "layers.1.blocks.0.attn.qkv.weight": s["layers.1.blocks.0.attn.qkv.weight"][:-3]},
         r"1 shapes do not fit after the adaptation \(layers\.1\.blocks\.0\.attn\.qkv\.weight \(93, 32\) "
         r"\(encoder \(96, 32\)\)\)"),
        (lambda s: {**s, "extra.weight": torch.zeros(2)}, r"1 keys are not the encoder's \(extra\.weight\)"),
    ],
    ids=["prefix", "missing", "shape", "unexpected"],
)
def test_a_file_that_does_not_fit_is_refused_naming_the_keys(tmp_path, edit, message):
    from hope_model.model.pretrained import PretrainedMismatchError

    path = _tiny_file(tmp_path / "bad.safetensors", edit)
    with pytest.raises(PretrainedMismatchError, match=message) as info:
        _tiny_encoder(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_a_file_equal_to_the_random_init_is_refused(tmp_path):
    """A file of untrained weights (here: the very init the encoder draws with the same seed) loaded nothing."""
    from hope_model.model.pretrained import PretrainedMismatchError

    torch.manual_seed(5)
    src = timm.create_model(NAME, pretrained=False, in_chans=98, img_size=256, patch_size=2, **TINY)
    save_file({k: v.contiguous() for k, v in src.state_dict().items()}, str(tmp_path / "init.safetensors"))
    torch.manual_seed(5)
    with pytest.raises(PretrainedMismatchError, match="every weight equals the swin encoder's random init"):
        _tiny_encoder(tmp_path / "init.safetensors")


def test_hope_train_logs_the_loaded_weights_and_pins_their_hash_and_refuses_a_wrong_one(tmp_path, caplog):
    from click.testing import CliRunner

    from hope_model.cli import train_main
    from occflow_testing import train_data as h

    shards = h.write_dataset(tmp_path / "ds", h.rasterized_samples(1, seed=71), "zarr", per_shard=1)
    good = _tiny_file(tmp_path / "swin.safetensors")
    bad = _tiny_file(tmp_path / "bad.safetensors", lambda s: {f"backbone.{k}": v for k, v in s.items()})
    base = ["--shards", str(shards), "--variant", "swin", "--preset", "tiny", "--max-steps", "1", "--batch-size", "1",
            "--quiet"]
    runner = CliRunner()

    wrong = runner.invoke(train_main, base + ["--out", str(tmp_path / "r0"), "--pretrained", str(good),
                                              "--model-option", f'swin_pretrained_sha256="{"0" * 64}"'])
    assert wrong.exit_code == 1 and not (tmp_path / "r0" / "last.pt").exists()
    lines = [x for x in wrong.output.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: ") and "SHA-256 is " in lines[0], wrong.output

    mis = runner.invoke(train_main, base + ["--out", str(tmp_path / "r1"), "--pretrained", str(bad)])
    assert mis.exit_code == 1 and "strip it" in mis.output and len(mis.output.strip().splitlines()) == 1, mis.output

    with caplog.at_level("INFO", logger="hope_model.training"):  # prepare logs what it loaded
        ok = runner.invoke(train_main, base + ["--out", str(tmp_path / "r2"), "--pretrained", str(good)])
    assert ok.exit_code == 0, ok.output
    digest = sha256_file(good)
    config = json.loads((tmp_path / "r2" / "config.json").read_text())
    assert config["model"]["overrides"] == {"swin_pretrained_file": str(good), "swin_pretrained_sha256": digest}
    events = [json.loads(x) for x in (tmp_path / "r2" / "metrics.jsonl").read_text().splitlines()]
    (pre,) = [e for e in events if e.get("event") == "pretrained"]
    assert pre["sha256"] == digest and pre["encoder"] == "swin" and pre["tensors_changed"] == 81
    assert any(digest in r.getMessage() and "differ from a fresh random init" in r.getMessage() for r in caplog.records)
