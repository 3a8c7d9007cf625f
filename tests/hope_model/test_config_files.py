"""The packaged configs: the report's recipes and Table 2's rows resolve; each switch does what its row says."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from hope_model import create_model
from hope_model.cli import resolve_train_config
from hope_model.config_files import config_path, describe, list_configs, load_config, merge
from hope_model.training.losses import hope_loss, sigmoid_focal_loss
from hope_model.model.registry import model_config
from hope_model.training.train_config import config_from_dict

ROOT = Path(__file__).resolve().parents[2]
ROWS = {1: "table2-1-baseline", 2: "table2-2-focal", 3: "table2-3-traced", 4: "table2-4-enriched",
        5: "table2-5-latent", 6: "table2-6-st-decoder", 7: "table2-7-swin", 8: "table2-8-st3d", 9: "table2-9-tta"}
# row -> (the row it adds to, the HopeConfig fields that differ from it)
STEPS = {2: (1, {"focal"}), 3: (2, {"traced"}), 4: (3, {"enriched_inputs"}), 5: (4, {"latent"}),
         6: (5, {"st_decoder"}), 7: (6, {"use_swin"}), 8: (6, {"use_3d"}), 9: (8, {"tta"})}
# row -> the variant its encoder switches make
VARIANTS = {**dict.fromkeys(range(1, 7), "regnet"), 7: "swin", 8: "3d", 9: "3d"}


def train_config(name: str):
    return config_from_dict(merge(load_config(name), {"out": "run", "data": {"shards": "ds"}}))


def hope_config(name: str, preset: str | None = None):
    m = train_config(name).model
    return model_config(m.variant, preset or m.preset, m.grid or "paper", **m.overrides)


def test_every_packaged_config_loads_resolves_and_describes_itself():
    names = list_configs()
    assert {"paper-hope-swin", "paper-hope-3d", "table2-base", *ROWS.values()} <= set(names)
    for name in names:
        cfg = train_config(name)
        assert describe(name)
        assert config_path(name).parent.name == "configs"
        if name != "table2-base":
            hope_config(name)  # a valid HopeConfig
        assert json.loads(json.dumps(cfg.to_dict()))  # what RUN/config.json gets


def test_the_paper_recipes():
    swin, three = train_config("paper-hope-swin"), train_config("paper-hope-3d")
    for cfg, variant, epochs in ((swin, "swin", 4), (three, "3d", 2)):
        assert cfg.epochs == epochs and cfg.max_steps is None
        assert (cfg.model.variant, cfg.model.preset, cfg.model.grid) == (variant, "paper", "paper")
        o = cfg.optim
        assert (o.lr, o.weight_decay, o.warmup_steps, o.min_lr) == (2.5e-4, 0.01, 0, 0.0)  # AdamW, plain cosine
        assert o.grad_clip == 0 and o.decay_norms_and_biases  # the project's additions are off
        assert cfg.swa.epochs == 1 and cfg.swa.lr < o.lr  # one SWA epoch at a reduced rate, greedy
    assert hope_config("paper-hope-swin").use_swin and hope_config("paper-hope-3d").use_3d
    assert not hope_config("paper-hope-swin").use_3d and not hope_config("paper-hope-3d").use_swin
    # the report's traced loss, its exact gradient into the flow (docs/MODEL.md: why, and the bounded options)
    assert all(hope_config(n).traced_flow_floor == 0.0 for n in ("paper-hope-swin", "paper-hope-3d", *ROWS.values()))


def test_table2_setting_is_in_every_row():
    for name in ROWS.values():
        cfg = train_config(name)
        assert cfg.epochs == 5 and cfg.data.fraction == 0.1 and cfg.swa.epochs == 0
        assert cfg.model.grid == "challenge" and cfg.model.preset == "paper"  # 80 m x 80 m inputs
    base = hope_config(ROWS[1])
    assert not any(getattr(base, s) for s in ("focal", "traced", "enriched_inputs", "latent", "st_decoder",
                                              "use_swin", "use_3d", "tta"))


@pytest.mark.parametrize("row", sorted(STEPS))
def test_each_row_changes_exactly_its_switch(row):
    prev, fields = STEPS[row]
    before, after = hope_config(ROWS[prev]), hope_config(ROWS[row])
    a, b = before.to_dict(), after.to_dict()
    assert {k for k in a if a[k] != b[k]} == fields
    assert all(b[f] for f in fields)
    assert (before.variant, after.variant) == (VARIANTS[prev], VARIANTS[row])


def _outputs(batch, seed=0):
    g = torch.Generator().manual_seed(seed)
    shape = batch["gt_vehicles_observed_occupancy"].shape
    return {"observed_occupancy_logits": torch.randn(shape, generator=g),
            "occluded_occupancy_logits": torch.randn(shape, generator=g),
            "flow": torch.randn(*shape, 2, generator=g), "kl": torch.tensor(0.5)}


def test_each_switch_does_what_its_row_says(make_batch):
    """focal, traced: the loss; enriched: the inputs read; latent, ST decoder, +swin, +ST3D: the modules; TTA: the
    predictions (the same weights, with and without row 9's switch)."""
    batch = make_batch("challenge", 1)
    cfgs = {r: hope_config(n, preset="tiny") for r, n in ROWS.items()}
    out = _outputs(batch)
    obs = batch["gt_vehicles_observed_occupancy"]
    _, p1 = hope_loss(out, batch, cfgs[1])
    _, p2 = hope_loss(out, batch, cfgs[2])
    _, p3 = hope_loss(out, batch, cfgs[3])
    assert p1["observed_occupancy"] == pytest.approx(
        float(F.binary_cross_entropy_with_logits(out["observed_occupancy_logits"], obs))
    )
    assert p2["observed_occupancy"] == pytest.approx(float(sigmoid_focal_loss(out["observed_occupancy_logits"], obs)))
    assert p2["traced"] == 0.0 and p3["traced"] > 0 and p1["kl"] == 0.0
    _, p4 = hope_loss(out, batch, cfgs[4])
    _, p5 = hope_loss(out, batch, cfgs[5])
    assert p4["kl"] == 0.0 and p5["kl"] == pytest.approx(cfgs[5].prob_weight * 0.5)  # the latent row adds the KL
    models = {}
    for r in (3, 4, 5, 6, 7, 8):
        torch.manual_seed(0)
        models[r] = create_model(**{k: getattr(cfgs[r], k) for k in ("variant", "preset", "grid")},
                                 **{k: v for k, v in cfgs[r].to_dict().items()
                                    if k not in ("preset", "grid", "use_swin", "use_3d")}).eval()
    # enriched inputs: row 3 reads only occupancy + road_all, row 4 every channel
    from hope_model.model.hope import basic_input_mask

    other = dict(batch, input_2d=batch["input_2d"] + (1 - basic_input_mask()).view(1, -1, 1, 1))
    with torch.no_grad():
        same = models[3](batch)["flow"].equal(models[3](other)["flow"])
        differs = not models[4](batch)["flow"].equal(models[4](other)["flow"])
    assert same and differs
    assert models[4].latent is None and models[5].latent is not None
    assert not hasattr(models[5], "fpn3d") and hasattr(models[6], "fpn3d") and hasattr(models[6], "refiner")
    assert models[6].swin is None and models[6].sparse3d is None
    assert models[7].swin is not None and models[7].sparse3d is None
    assert models[8].sparse3d is not None and models[8].swin is None
    # the encoder a row adds feeds the prediction: shifting its weights changes the flow
    for r, part in ((7, "swin"), (8, "sparse3d")):
        shifted = copy.deepcopy(models[r])
        with torch.no_grad():
            for p in getattr(shifted, part).parameters():
                p.add_(0.05)
            assert not shifted(batch)["flow"].equal(models[r](batch)["flow"])
    # TTA: row 9 is row 8's model predicted with test-time augmentation (hope-predict and validation read cfg.tta)
    from hope_model.inference.predict import LoadedModel, predict_batches
    from hope_model.inference.tta import combine_tta, probabilities, rotate_batch

    m = models[8]
    plain = predict_batches([LoadedModel(Path("8"), m, {}, cfgs[8])], batch, None, False, 256)
    with_tta = predict_batches([LoadedModel(Path("9"), m, {}, cfgs[9])], batch, None, False, 256)
    with torch.no_grad():
        expected = combine_tta(probabilities(m(batch)), probabilities(m(rotate_batch(batch, 256))), 0.25)
    assert not torch.allclose(plain["flow"], with_tta["flow"])
    torch.testing.assert_close(with_tta["flow"], expected["flow"])
    assert torch.equal(with_tta["observed_occupancy"], plain["observed_occupancy"])


def test_config_files_extend_resolve_and_fail_clearly(tmp_path):
    base = tmp_path / "base.json"
    base.write_text(json.dumps({"epochs": 3, "optim": {"lr": 1e-3, "weight_decay": 0.1}}))
    top = tmp_path / "top.json"
    top.write_text(json.dumps({"extends": "base.json", "description": "x", "optim": {"lr": 5e-4}}))
    assert load_config(top) == {"epochs": 3, "optim": {"lr": 5e-4, "weight_decay": 0.1}}
    loop = tmp_path / "loop.json"
    loop.write_text(json.dumps({"extends": "loop.json"}))
    with pytest.raises(ValueError, match="loops back"):
        load_config(loop)
    with pytest.raises(ValueError, match="neither a file nor a packaged config; packaged: \\[.*paper-hope-swin"):
        load_config("paper-hope-vit")
    # flags on top of a packaged config: --max-steps replaces its epochs; several --shards; --pretrained
    cfg = resolve_train_config(
        "paper-hope-swin", {"out": "o", "shards": ("a", "b"), "max_steps": 7}, (), "w.safetensors"
    )
    assert cfg.max_steps == 7 and cfg.epochs is None and cfg.data.shards == ["a", "b"]
    assert cfg.model.overrides == {"traced_flow_floor": 0.0, "swin_pretrained_file": "w.safetensors"}
    assert cfg.optim.grad_clip == 0
    cfg = resolve_train_config(str(base), {"out": "o", "shards": ("a",), "epochs": 2})
    assert cfg.epochs == 2 and cfg.data.shards == "a"
    with pytest.raises(ValueError, match="not both"):
        config_from_dict({"out": "o", "max_steps": 3, "epochs": 2})


def test_the_table2_script_lists_the_rows_and_runs_one(tmp_path):
    from occflow_testing import train_data as h

    shards = h.write_dataset(tmp_path / "ds", h.rasterized_samples(2, seed=81), "zarr", per_shard=2)
    script = str(ROOT / "scripts" / "table2.py")
    listed = subprocess.run([sys.executable, script, "--list"], capture_output=True, text=True, check=True).stdout
    assert "table2-9-tta" in listed and len(listed.strip().splitlines()) == 10
    bad = subprocess.run([sys.executable, script, "12"], capture_output=True, text=True)
    assert bad.returncode == 2 and "no Table 2 row '12'" in bad.stderr
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, script, "3", "--shards", str(shards), "--out", str(run), "--preset", "tiny",
                           "--max-steps", "2", "--batch-size", "1", "--num-workers", "0", "--device", "cpu",
                           "--log-every", "1", "--quiet"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "switches on: focal, traced" in proc.stderr
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["model"]["overrides"] == {"traced_flow_floor": 0.0, "focal": True, "traced": True,
                                         "enriched_inputs": False, "latent": False, "st_decoder": False, "tta": False}
    assert cfg["data"]["fraction"] == 0.1 and cfg["model"]["grid"] == "challenge" and cfg["max_steps"] == 2
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    logged = [x for x in lines if "loss" in x]
    assert [x["step"] for x in logged] == [1, 2] and all(x["traced"] > 0 and x["kl"] == 0 for x in logged)
