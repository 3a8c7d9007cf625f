from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from hope_model.model.config import HopeConfig
from hope_model.training.losses import (
    bounded_flow_path,
    flow_loss,
    hope_loss,
    probability_focal_loss,
    sigmoid_focal_loss,
    traced_loss,
)
from hope_model.training.warp import warp_bilinear

K, S = 8, 256


def test_focal_equals_hand_computed_value():
    logits = torch.tensor([0.0, 2.0])
    target = torch.tensor([1.0, 0.0])
    # positive at p = 0.5: alpha 0.25 * (1 - 0.5)^2 * ln 2; negative at p = sigmoid(2): 0.75 * p^2 * -ln(1 - p)
    p = 1 / (1 + math.exp(-2.0))
    expected = (0.25 * 0.25 * math.log(2) + 0.75 * p**2 * -math.log(1 - p)) / 2
    assert expected == pytest.approx(0.640440, abs=1e-6)
    assert float(sigmoid_focal_loss(logits, target, 0.25, 2.0)) == pytest.approx(expected, rel=1e-6)
    assert float(probability_focal_loss(torch.sigmoid(logits), target, 0.25, 2.0)) == pytest.approx(expected, rel=1e-5)
    # gamma 0 and no alpha: plain cross-entropy
    ce = F.binary_cross_entropy_with_logits(logits, target)
    assert float(sigmoid_focal_loss(logits, target, -1, 0.0)) == pytest.approx(float(ce), rel=1e-6)


def test_flow_loss_is_smooth_l1_weighted_by_occupancy():
    pred = torch.zeros(1, 1, 2, 2, 2)
    true = torch.zeros(1, 1, 2, 2, 2)
    true[0, 0, 0, 0] = torch.tensor([2.0, 0.0])  # smooth-L1 1.5
    true[0, 0, 0, 1] = torch.tensor([0.5, 0.0])  # smooth-L1 0.125
    true[0, 0, 1, 1] = torch.tensor([9.0, 9.0])  # unoccupied: ignored
    weight = torch.tensor([[[[1.0, 1.0], [0.0, 0.0]]]])
    assert float(flow_loss(pred, true, weight)) == pytest.approx((1.5 + 0.125) / 2)


def _moving_box():
    """One box moving 3 px right and 2 px down per waypoint; backward flow (-3, -2) inside the box at each step."""
    origin = torch.zeros(1, K, S, S)
    occ = torch.zeros(1, K, S, S)
    flow = torch.zeros(1, K, S, S, 2)
    for k in range(K):
        r, c = 100 + 2 * k, 80 + 3 * k
        origin[0, k, r : r + 10, c : c + 20] = 1
        occ[0, k, r + 2 : r + 12, c + 3 : c + 23] = 1
        flow[0, k, r + 2 : r + 12, c + 3 : c + 23] = torch.tensor([-3.0, -2.0])
    return origin, occ, flow


def _batch(origin, occ, flow):
    return {
        "gt_vehicles_observed_occupancy": occ,
        "gt_vehicles_occluded_occupancy": torch.zeros_like(occ),
        "gt_vehicles_flow_origin_occupancy": origin,
        "gt_vehicles_flow": flow,
    }


def test_traced_loss_is_near_zero_for_a_perfect_prediction():
    origin, occ, flow = _moving_box()
    cfg = HopeConfig()
    perfect = {
        "observed_occupancy_logits": occ * 40 - 20,
        "occluded_occupancy_logits": torch.full_like(occ, -20.0),
        "flow": flow,
    }
    good = float(traced_loss(perfect, origin, occ, cfg))
    assert good < 1e-5
    wrong = dict(perfect, flow=-flow)  # warps the origin away from the box
    assert float(traced_loss(wrong, origin, occ, cfg)) > 1000 * max(good, 1e-9)


def test_hope_loss_parts_weights_and_switches():
    torch.manual_seed(0)
    origin, occ, flow = _moving_box()
    batch = _batch(origin, occ, flow)
    outputs = {
        "observed_occupancy_logits": torch.randn(1, K, S, S),
        "occluded_occupancy_logits": torch.randn(1, K, S, S),
        "flow": torch.randn(1, K, S, S, 2),
        "kl": torch.tensor(0.75),
    }
    cfg = HopeConfig()
    total, parts = hope_loss(outputs, batch, cfg)
    assert float(total) == pytest.approx(parts["occupancy"] + parts["flow"] + parts["traced"] + parts["kl"], rel=1e-6)
    assert parts["total"] == pytest.approx(float(total))
    assert parts["kl"] == pytest.approx(0.75)
    l_obs = float(sigmoid_focal_loss(outputs["observed_occupancy_logits"], occ))
    assert parts["observed_occupancy"] == pytest.approx(l_obs, rel=1e-6)
    assert parts["occupancy"] == pytest.approx(500 * (l_obs + parts["occluded_occupancy"]), rel=1e-6)
    assert parts["traced"] == pytest.approx(500 * float(traced_loss(outputs, origin, occ, cfg)), rel=1e-6)

    _, ce_parts = hope_loss(outputs, batch, cfg.replace(focal=False, traced=False, latent=False))
    ce = float(F.binary_cross_entropy_with_logits(outputs["observed_occupancy_logits"], occ))
    assert ce_parts["observed_occupancy"] == pytest.approx(ce, rel=1e-6)
    assert ce_parts["traced"] == 0.0 and ce_parts["kl"] == 0.0
    assert ce_parts["flow"] == pytest.approx(parts["flow"])


def test_hope_loss_backpropagates_to_every_output():
    origin, occ, flow = _moving_box()
    outputs = {
        "observed_occupancy_logits": torch.zeros(1, K, S, S, requires_grad=True),
        "occluded_occupancy_logits": torch.zeros(1, K, S, S, requires_grad=True),
        "flow": torch.full((1, K, S, S, 2), 0.3, requires_grad=True),
        "kl": torch.tensor(0.1, requires_grad=True),
    }
    total, _ = hope_loss(outputs, _batch(origin, occ, flow), HopeConfig())
    total.backward()
    for name, t in outputs.items():
        assert t.grad is not None and bool(t.grad.abs().sum() > 0), name


def _missed_warp_case():
    """4x4, one occupied cell (1, 2) whose flow lands 0.999 px past the only origin cell (1, 0): W = 0.001 there."""
    origin = torch.zeros(1, 1, 4, 4)
    origin[0, 0, 1, 0] = 1.0
    true_occ = torch.zeros(1, 1, 4, 4)
    true_occ[0, 0, 1, 2] = 1.0
    flow = torch.zeros(1, 1, 4, 4, 2)
    flow[0, 0, 1, 2, 0] = -1.001  # samples col 0.999: 0.001 * origin[1, 0] + 0.999 * origin[1, 1]
    logits = torch.zeros(1, 1, 4, 4)  # observed 0.5, occluded ~0: O = 0.5 everywhere
    return origin, true_occ, flow, logits


def _traced_grads(cfg, origin, true_occ, flow, obs_logits, occ_logits):
    f = flow.clone().requires_grad_()
    obs = obs_logits.clone().requires_grad_()
    outputs = {"observed_occupancy_logits": obs, "occluded_occupancy_logits": occ_logits, "flow": f}
    loss = traced_loss(outputs, origin, true_occ, cfg)
    g_flow, g_obs = torch.autograd.grad(loss, [f, obs], allow_unused=True)
    return float(loss.detach()), (torch.zeros_like(f) if g_flow is None else g_flow), g_obs


def test_traced_flow_gradient_is_floored_exact_or_detached():
    """Regression: d(-log W O)/d(dx) = 1/W = 1000 at the missed cell (per cell of the mean: / 16) swamped the flow
    loss. Bounded (default): O / max(p_true, floor) = 0.5 / 0.1 = 5; exact with floor 0; none when detached.
    The loss value and the occupancy's gradient are the same in all three."""
    origin, true_occ, flow, logits = _missed_warp_case()
    value = (-math.log(0.001 * 0.5) - math.log(1 - 0.5)) / 16  # the miss, and origin cell (1, 0) where W = 1, O = 0.5
    assert HopeConfig().traced_flow_gradient and HopeConfig().traced_flow_floor == 0.1
    cases = (
        (HopeConfig(traced_focal_weight=0.0), 5.0 / 16),
        (HopeConfig(traced_focal_weight=0.0, traced_flow_floor=0.0), 1000.0 / 16),
        (HopeConfig(traced_focal_weight=0.0, traced_flow_gradient=False), 0.0),
    )
    for cfg, expected in cases:
        loss, g_flow, g_obs = _traced_grads(cfg, origin, true_occ, flow, logits, logits - 40)
        assert loss == pytest.approx(value, rel=1e-4)
        assert float(g_flow[0, 0, 1, 2, 0]) == pytest.approx(expected, rel=1e-3)
        # occupancy: d(-log(W O))/d logit = -(1 - O) = -0.5 at the miss; d(-log(1 - O))/d logit = O = 0.5 at (1, 0)
        assert float(g_obs[0, 0, 1, 2]) * 16 == pytest.approx(-0.5, rel=1e-3)
        assert float(g_obs[0, 0, 1, 0]) * 16 == pytest.approx(0.5, rel=1e-3)


def test_floor_bounds_false_positives_too_and_leaves_confident_cells_exact():
    """An empty true cell where the flow lands on the object and O ~ 1: -log(1 - W O) has d/dW = O / (1 - W O),
    ~1e4 here; the floor bounds it to O / floor. A cell whose true-label probability is above the floor is exact."""
    origin = torch.zeros(1, 1, 4, 4)
    origin[0, 0, 1, 0] = 1.0
    true_occ = torch.zeros(1, 1, 4, 4)
    flow = torch.zeros(1, 1, 4, 4, 2)
    flow[0, 0, 1, 1, 0] = -0.9999  # samples col 0.0001 of row 1: W = 0.9999
    flow[0, 0, 0, 2] = torch.tensor([-1.5, 1.0])  # samples (row 1, col 0.5): W = 0.5, p_true = 0.5 >= floor
    logits = torch.full((1, 1, 4, 4), 20.0)  # O = 1
    cfg = HopeConfig(traced_focal_weight=0.0)
    _, exact, _ = _traced_grads(cfg.replace(traced_flow_floor=0.0), origin, true_occ, flow, logits, logits - 60)
    _, bounded, _ = _traced_grads(cfg, origin, true_occ, flow, logits, logits - 60)
    # d/d(dx) = O / (1 - W) * dW/dx, dW/dx = origin[1, 1] - origin[1, 0] = -1 (per cell of the mean: / 16)
    assert float(exact[0, 0, 1, 1, 0]) * 16 == pytest.approx(-1.0 / (1 - 0.9999), rel=2e-2)
    assert float(bounded[0, 0, 1, 1, 0]) * 16 == pytest.approx(-1.0 / 0.1, rel=1e-3)
    assert float(bounded.abs().max()) * 16 <= 1.0 / 0.1 * (1 + 1e-4)
    # wherever p_true >= floor the bounded gradient is the exact one
    w = warp_bilinear(origin, flow)
    p_true = 1 - (w * 1.0).clamp(1e-6, 1 - 1e-6)
    confident = (p_true >= 0.1)[..., None].expand_as(exact)
    torch.testing.assert_close(bounded[confident], exact[confident], rtol=1e-6, atol=0)
    assert bool(confident[0, 0, 0, 2].all())
    assert float(bounded[0, 0, 0, 2, 0]) * 16 == pytest.approx(-1.0 / (1 - 0.5), rel=1e-4)  # O / (1 - p) * dW/dx


def test_bounded_flow_path_is_identity_in_value_with_a_scaled_gradient():
    x = torch.tensor([0.001, 0.05, 0.3, 0.9], requires_grad=True)
    p_true = torch.tensor([0.001, 0.05, 0.3, 0.9])
    y = bounded_flow_path(x, p_true, 0.1)
    assert torch.equal(y.detach(), x.detach())
    (g,) = torch.autograd.grad(y.sum(), x)
    assert g.tolist() == pytest.approx([0.01, 0.5, 1.0, 1.0])
    assert bounded_flow_path(x, p_true, 0.0) is x


def test_detached_hope_loss_gradient_on_flow_is_the_flow_terms():
    torch.manual_seed(0)
    origin, occ, flow = _moving_box()
    f = torch.randn(1, K, S, S, 2, requires_grad=True)
    outputs = {
        "observed_occupancy_logits": torch.randn(1, K, S, S),
        "occluded_occupancy_logits": torch.randn(1, K, S, S),
        "flow": f,
        "kl": torch.tensor(0.0),
    }
    detached = HopeConfig(traced_flow_gradient=False)
    total, parts = hope_loss(outputs, _batch(origin, occ, flow), detached)
    assert parts["traced"] > 0
    (g_total,) = torch.autograd.grad(total, f)
    (g_flow,) = torch.autograd.grad(flow_loss(f, flow, occ), f)
    assert torch.allclose(g_total, g_flow, rtol=1e-6, atol=1e-12)
    # with the default (bounded) traced gradient the traced term reaches the flow, the value is the same
    total_b, parts_b = hope_loss(outputs, _batch(origin, occ, flow), HopeConfig())
    assert parts_b["traced"] == pytest.approx(parts["traced"], rel=1e-6)
    (g_b,) = torch.autograd.grad(total_b, f)
    assert float((g_b - g_flow).abs().sum()) > 0


def test_clip_bound_clips_each_cell_at_one_over_floor_whatever_the_occupancy():
    """"clip": the miss (W = 0.001, O = 0.5) has exact d/d(dx) = O / p_true = 1 / W = 1000, clipped to 1 / floor =
    10; a cell the flow lands squarely on (W = 1) keeps its exact gradient even at the prior-like O = 0.02, where
    "probability" scales it by p_true / floor = 0.2."""
    origin, true_occ, flow, logits = _missed_warp_case()
    cfg = HopeConfig(traced_focal_weight=0.0, traced_flow_bound="clip")
    _, g, _ = _traced_grads(cfg, origin, true_occ, flow, logits, logits - 40)
    assert float(g[0, 0, 1, 2, 0]) == pytest.approx(10.0 / 16, rel=1e-3)

    # the object cell's flow lands a quarter pixel right of the origin cell: W = 0.75
    flow2 = torch.zeros(1, 1, 4, 4, 2)
    flow2[0, 0, 1, 2, 0] = -1.75  # samples col 0.25: W = 0.75, dW/dx = origin[1, 1] - origin[1, 0] = -1
    low = torch.full((1, 1, 4, 4), math.log(0.02 / 0.98))  # O = 0.02
    grads = {}
    for bound in ("clip", "probability"):
        for floor in (0.1, 0.0):
            c = HopeConfig(traced_focal_weight=0.0, traced_flow_bound=bound, traced_flow_floor=floor)
            grads[bound, floor] = float(_traced_grads(c, origin, true_occ, flow2, low, low - 40)[1][0, 0, 1, 2, 0])
    exact = grads["clip", 0.0]
    assert exact == pytest.approx(1 / 0.75 / 16, rel=1e-3) and grads["probability", 0.0] == exact
    assert grads["clip", 0.1] == pytest.approx(exact, rel=1e-6)
    assert grads["probability", 0.1] == pytest.approx(exact * 0.75 * 0.02 / 0.1, rel=1e-3)
    with pytest.raises(ValueError, match="traced_flow_bound"):
        HopeConfig(traced_flow_bound="warp")


def test_losses_run_in_float32_outside_autocast_whatever_region_calls_them():
    torch.manual_seed(0)
    origin, occ, flow = _moving_box()
    batch = _batch(origin, occ, flow)
    outputs = {
        "observed_occupancy_logits": torch.randn(1, K, S, S).bfloat16().requires_grad_(),
        "occluded_occupancy_logits": torch.randn(1, K, S, S).bfloat16(),
        "flow": torch.randn(1, K, S, S, 2).bfloat16().requires_grad_(),
        "kl": torch.tensor(0.5, dtype=torch.bfloat16),
    }
    want, want_parts = hope_loss({k: v.detach().float() for k, v in outputs.items()}, batch, HopeConfig())
    with torch.autocast("cpu", dtype=torch.bfloat16):
        total, parts = hope_loss(outputs, batch, HopeConfig())
    assert total.dtype == torch.float32 and float(total.detach()) == float(want) and parts == want_parts
    total.backward()
    assert outputs["flow"].grad.dtype == torch.bfloat16 and bool(outputs["flow"].grad.abs().sum() > 0)
