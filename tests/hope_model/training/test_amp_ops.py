"""Every packaged config's training and validation step under autocast, op by op: nothing CUDA autocast refuses,
no reduced precision in a loss or a metric.

A CPU run cannot fail where CUDA autocast refuses an op (CPU autocast runs binary_cross_entropy, CUDA's raises
"unsafe to autocast"), so each config — shrunk to the tiny preset on the challenge grid, one optimizer step and one
validation pass of hope-train's own loop with bf16 CPU autocast turned on — runs under `OpRecorder`, which asks CUDA
autocast's kernels about every op run inside an autocast region. The loss (hope_loss and the latent KL) and the
validation metrics are labelled regions; every op in them must run in float32.
"""

from __future__ import annotations

import json

import pytest
import torch

import hope_model.model.aggregator.latent as latent_mod
import hope_model.training.losses as losses_mod
import hope_model.training.prepare as prepare_mod
import hope_model.training.train as train_mod
import hope_model.training.validation as validation_mod
from hope_model.config_files import list_configs, load_config, merge
from hope_model.model.registry import model_config
from hope_model.training.train_config import config_from_dict
from occflow_testing import train_data
from occflow_testing.autocast_ops import OpRecorder


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("amp")
    h = train_data
    return {
        "train": h.write_dataset(root / "train", h.rasterized_samples(1, seed=61), "zarr", per_shard=1),
        "val": h.write_dataset(root / "val", h.rasterized_samples(1, seed=62), "zarr", per_shard=1),
    }


def shrunk(name: str, data, out) -> dict:
    """The packaged config `name` at CPU size: tiny preset, challenge grid, batch 1, one step, one validation, no SWA.

    Everything else — autocast, the optimizer, the loss switches and weights — is the config's own.
    """
    return merge(load_config(name), {
        "out": str(out), "max_steps": 1, "epochs": None, "progress": False, "seed": 0,
        "data": {"shards": str(data["train"]), "val_shards": str(data["val"]), "batch_size": 1, "num_workers": 0,
                 "fraction": 1.0, "max_eval_samples": 1},
        "model": {"preset": "tiny", "grid": "challenge"},
        "swa": {"epochs": 0},
    })


def distinct_configs() -> dict[str, list[str]]:
    """Packaged config -> the configs that shrink to the same model and loss (the first one runs for all)."""
    groups: dict[str, list[str]] = {}
    for name in list_configs():
        d = load_config(name)
        m = d.get("model", {})
        key = json.dumps(model_config(m.get("variant", "swin"), "tiny", "challenge", **m.get("overrides", {}))
                         .to_dict(), sort_keys=True)
        groups.setdefault(key, []).append(name)
    return {names[0]: names for names in groups.values()}


GROUPS = distinct_configs()


def test_every_packaged_config_is_covered():
    covered = sorted(n for names in GROUPS.values() for n in names)
    assert covered == list_configs() and {"paper-hope-swin", "paper-hope-3d", "table2-9-tta"} <= set(covered)
    assert len(GROUPS) >= 9  # Table 2's nine rows shrink to distinct models (row 9 differs by its TTA switch)


@pytest.fixture
def one_thread():
    """One torch thread: the test is about ops, and 2 OpenMP threads on a shared 2-core VM mostly spin."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("name", sorted(GROUPS))
def test_autocast_step_runs_nothing_cuda_refuses_and_losses_in_float32(name, data, tmp_path, monkeypatch, one_thread):
    cfg = config_from_dict(shrunk(name, data, tmp_path / "run"))
    assert cfg.amp, f"{name}: the packaged configs train with autocast"
    monkeypatch.setattr(prepare_mod, "autocast_dtype", lambda device, amp: torch.bfloat16 if amp else None)
    rec = OpRecorder("cpu")
    rec.wrap(monkeypatch, losses_mod, "hope_loss", "loss")
    rec.wrap(monkeypatch, latent_mod, "kl_term", "loss")
    rec.wrap(monkeypatch, latent_mod, "mean_of_terms", "loss")
    rec.wrap(monkeypatch, validation_mod, "evaluate", "validation")
    rec.wrap(monkeypatch, validation_mod, "per_scenario_metrics_torch", "metrics")
    with rec:
        result = train_mod.train(cfg)
    assert result.step == 1 and result.last_eval is not None and result.last_eval["num_scenarios"] == 1

    assert not rec.refused, f"{name} (standing for {GROUPS[name]}): CUDA autocast refuses {rec.refused}"
    loss_ops = rec.where(region="loss")
    metric_ops = rec.where(region="metrics")
    assert loss_ops and metric_ops
    bad = sorted({f"{o.name} {o.inputs}->{o.outputs}" for o in loss_ops + metric_ops if o.reduced()})
    assert not bad, f"{name}: reduced precision inside a loss or metric: {bad}"
    assert not [o for o in loss_ops + metric_ops if o.in_autocast], f"{name}: a loss or metric ran inside autocast"
    # not vacuous: the model itself ran in bf16, in training and in validation
    train_fwd = [o for o in rec.ops if o.phase is None and o.in_autocast and torch.bfloat16 in o.outputs]
    val_fwd = [o for o in rec.where(phase="validation") if o.in_autocast and torch.bfloat16 in o.outputs]
    assert len(train_fwd) > 50 and len(val_fwd) > 20
    if model_config_of(cfg).traced:
        assert any(o.name == "aten::grid_sampler_2d" for o in loss_ops)  # the traced loss's warp was recorded


def model_config_of(cfg):
    return model_config(cfg.model.variant, cfg.model.preset, "challenge", **cfg.model.overrides)
