from __future__ import annotations

import math

import torch

from hope_model.model.decoder import PlainHead, SharedHeads


@torch.no_grad()
def test_shared_heads_are_the_same_at_every_step_and_upsample_to_256():
    torch.manual_seed(0)
    heads = SharedHeads(4, 8)
    step = torch.randn(1, 4, 1, 128, 128)
    out = heads(step.expand(1, 4, 8, 128, 128).contiguous())
    assert out["observed_occupancy_logits"].shape == (1, 8, 256, 256)
    assert out["flow"].shape == (1, 8, 256, 256, 2)
    assert torch.allclose(out["flow"][:, 0], out["flow"][:, 7])  # same input every step -> same output
    full = heads(torch.randn(2, 4, 8, 256, 256))
    assert full["occluded_occupancy_logits"].shape == (2, 8, 256, 256)


@torch.no_grad()
def test_flow_channels_are_dx_dy_last():
    heads = SharedHeads(2, 4)
    torch.nn.init.zeros_(heads.flow[2].weight)
    heads.flow[2].bias.copy_(torch.tensor([1.5, -2.0]))
    out = heads(torch.randn(1, 2, 8, 256, 256))
    assert bool((out["flow"][..., 0] == 1.5).all()) and bool((out["flow"][..., 1] == -2.0).all())


def test_plain_head_predicts_all_steps_from_p1():
    out = PlainHead(6, 8, 8)(torch.randn(2, 6, 128, 128))
    assert out["observed_occupancy_logits"].shape == (2, 8, 256, 256) and out["flow"].shape == (2, 8, 256, 256, 2)
    six = PlainHead(6, 8, 6)(torch.randn(1, 6, 64, 64))  # Argoverse 2's waypoints
    assert six["occluded_occupancy_logits"].shape == (1, 6, 256, 256) and six["flow"].shape == (1, 6, 256, 256, 2)


@torch.no_grad()
def test_occupancy_starts_at_the_prior_and_flow_scale_multiplies_flow():
    torch.manual_seed(0)
    prior = math.log(0.01 / 0.99)
    heads = SharedHeads(4, 8, flow_scale=8.0)
    assert torch.allclose(heads.occupancy[-1].bias, torch.full((2,), prior))
    plain = PlainHead(4, 8, 8, flow_scale=8.0)
    bias = plain.net[-1].bias.view(8, 4)
    assert torch.allclose(bias[:, :2], torch.full((8, 2), prior)) and not torch.allclose(bias[:, 2:], bias[:, :2])
    unscaled = SharedHeads(4, 8)
    unscaled.load_state_dict(heads.state_dict())
    x = torch.randn(1, 4, 8, 32, 32)
    a, b = heads(x), unscaled(x)
    torch.testing.assert_close(a["flow"], 8 * b["flow"])
    assert torch.equal(a["observed_occupancy_logits"], b["observed_occupancy_logits"])
