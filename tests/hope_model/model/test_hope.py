from __future__ import annotations

import pytest
import torch

from occflow_data.schema.channels import ROAD_ALL, SPEED, VEHICLE_OCCUPANCY
from hope_model import create_model, list_models
from hope_model.training.losses import hope_loss

def _random_latent_heads(model) -> None:
    """Random last layers of the latent's distribution heads (zero at init, where the KL is exactly 0)."""
    with torch.no_grad():
        lat = model.latent
        for head in [*lat.present, *lat.future, lat.present_global, lat.future_global]:
            head[-1].weight.normal_(0, 0.1)
            head[-1].bias.normal_(0, 0.1)


OUTPUT_KEYS = {"observed_occupancy_logits", "occluded_occupancy_logits", "flow", "kl"}


def _check_outputs(out: dict, batch_size: int) -> None:
    assert set(out) == OUTPUT_KEYS
    assert out["observed_occupancy_logits"].shape == (batch_size, 8, 256, 256)
    assert out["occluded_occupancy_logits"].shape == (batch_size, 8, 256, 256)
    assert out["flow"].shape == (batch_size, 8, 256, 256, 2)
    assert out["kl"].shape == ()
    assert all(bool(torch.isfinite(v).all()) for v in out.values())


@pytest.mark.parametrize("grid, batch_size", [("challenge", 2), ("paper", 1)])
@pytest.mark.parametrize("variant", list_models())
def test_forward_backward_tiny(variant, grid, batch_size, make_batch):
    torch.manual_seed(0)
    model = create_model(variant, "tiny", grid).train()
    batch = make_batch(grid, batch_size)
    assert float(model(batch)["kl"].detach()) == 0.0  # distributions start as N(0, 1)
    _random_latent_heads(model)
    out = model(batch)
    _check_outputs(out, batch_size)
    assert float(out["kl"].detach()) > 0
    total, parts = hope_loss(out, batch, model.cfg)
    total.backward()
    assert parts["total"] > 0 and all(v == v for v in parts.values())
    missing = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert missing == []


@torch.no_grad()
def test_eval_is_deterministic_and_needs_no_ground_truth(make_batch):
    torch.manual_seed(0)
    model = create_model("3d", "tiny", "challenge").eval()
    _random_latent_heads(model)
    batch = make_batch("challenge", 2)
    inputs = {k: batch[k] for k in ("input_2d", "input_3d_coords", "input_3d_feats")}
    a, b = model(inputs), model(batch)
    _check_outputs(a, 2)
    assert float(a["kl"]) == 0.0 and float(b["kl"]) > 0  # KL reported when the ground truth is there
    for k in ("observed_occupancy_logits", "occluded_occupancy_logits", "flow"):
        assert torch.equal(a[k], b[k])  # inference uses the present mean either way
    one = model({k: v[:1] for k, v in inputs.items() if k == "input_2d"} | {
        "input_3d_coords": inputs["input_3d_coords"][inputs["input_3d_coords"][:, 0] == 0],
        "input_3d_feats": inputs["input_3d_feats"][inputs["input_3d_coords"][:, 0] == 0],
    })
    torch.testing.assert_close(one["flow"][0], a["flow"][0], atol=1e-4, rtol=1e-4)  # samples are independent


def test_training_with_latent_needs_ground_truth(make_batch):
    model = create_model("3d", "tiny", "challenge").train()
    batch = make_batch("challenge", 1)
    with pytest.raises(ValueError, match="needs the gt_vehicles_"):
        model({k: batch[k] for k in ("input_2d", "input_3d_coords", "input_3d_feats")})


@pytest.mark.parametrize(
    "overrides",
    [dict(st_decoder=False), dict(latent=False), dict(focal=False, traced=False)],
    ids=["plain-head", "no-latent", "ce-no-traced"],
)
def test_table2_switches(overrides, make_batch):
    torch.manual_seed(0)
    model = create_model("3d", "tiny", "challenge", **overrides).train()
    assert (model.swin is not None) == overrides.get("use_swin", False)
    assert (model.latent is None) == (overrides.get("latent") is False)
    batch = make_batch("challenge", 2)
    out = model(batch)
    _check_outputs(out, 2)
    total, parts = hope_loss(out, batch, model.cfg)
    total.backward()
    if overrides.get("latent") is False:
        assert float(out["kl"]) == 0.0 and parts["kl"] == 0.0
    if overrides.get("traced") is False:
        assert parts["traced"] == 0.0


@torch.no_grad()
def test_without_enriched_inputs_only_occupancy_and_road_all_matter(make_batch):
    torch.manual_seed(0)
    plain = create_model("swin", "tiny", "challenge", enriched_inputs=False).eval()
    batch = make_batch("challenge", 1)
    other = dict(batch, input_2d=batch["input_2d"].clone())
    other["input_2d"][:, SPEED] = 7.0  # an enriched channel
    a, b = plain(batch), plain(other)
    assert torch.equal(a["flow"], b["flow"])
    other["input_2d"][:, VEHICLE_OCCUPANCY.start] = 1.0 - other["input_2d"][:, VEHICLE_OCCUPANCY.start]
    other["input_2d"][:, ROAD_ALL] = 1.0
    assert not torch.allclose(plain(other)["flow"], a["flow"])


def test_wrong_input_size_names_the_grid(make_batch):
    model = create_model("swin", "tiny", "challenge").eval()
    with pytest.raises(ValueError, match="for grid 'challenge'"):
        model({"input_2d": torch.zeros(1, 98, 768, 768)})
