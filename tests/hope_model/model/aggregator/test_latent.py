from __future__ import annotations

import math

import pytest
import torch

from occflow_data.schema.grids import CHALLENGE, PAPER
import torch.nn.functional as F

from hope_model.model.aggregator import MultiScaleLatent, future_targets, gaussian_kl
from hope_model.model.aggregator.latent import downsampled_targets


def test_gaussian_kl_values():
    mu, ls = torch.randn(5), torch.randn(5)
    assert torch.equal(gaussian_kl(mu, ls, mu, ls), torch.zeros(5))
    # KL(N(1, 1) || N(0, 4)) = log 2 + (1 + 1) / 8 - 1/2
    got = gaussian_kl(torch.tensor(1.0), torch.tensor(0.0), torch.tensor(0.0), torch.tensor(math.log(2)))
    assert float(got) == pytest.approx(math.log(2) + 0.25 - 0.5, rel=1e-6)


def _targets(batch_size: int, grid):
    obs = torch.zeros(batch_size, 8, 256, 256)
    obs[:, 3, 10, 20] = 1
    flow = torch.zeros(batch_size, 8, 256, 256, 2)
    flow[:, 2, 5, 6] = torch.tensor([4.0, -2.0])
    batch = {
        "gt_vehicles_observed_occupancy": obs,
        "gt_vehicles_occluded_occupancy": torch.zeros_like(obs),
        "gt_vehicles_flow": flow,
    }
    return future_targets(batch, grid, 0.5)


def test_future_targets_layout_and_padding():
    y = _targets(1, PAPER)
    assert y.shape == (1, 32, 384, 384)  # 256 output cells + 64 a side
    assert y[0, 3, 64 + 10, 64 + 20] == 1 and y.sum() == 1 + 0.5 * (4 - 2)
    assert y[0, 16 + 2 * 2, 64 + 5, 64 + 6] == 2.0 and y[0, 16 + 2 * 2 + 1, 64 + 5, 64 + 6] == -1.0
    assert _targets(1, CHALLENGE).shape == (1, 32, 256, 256)
    assert future_targets({}, CHALLENGE, 1.0) is None


def _levels(batch_size: int):
    return [torch.randn(batch_size, 8, 128 // 2**i, 128 // 2**i) for i in range(6)]


def randomize_distribution_heads(lat: MultiScaleLatent) -> None:
    """Random weights in the last layers of the distribution heads (zero at init)."""
    with torch.no_grad():
        for head in [*lat.present, *lat.future, lat.present_global, lat.future_global]:
            head[-1].weight.normal_(0, 0.1)
            head[-1].bias.normal_(0, 0.1)


@torch.no_grad()
def test_distributions_start_as_standard_normals_with_zero_kl():
    torch.manual_seed(0)
    lat = MultiScaleLatent(8, 6, 3, 4, 32).train()
    _, kl = lat(_levels(2), _targets(2, CHALLENGE))
    assert float(kl.detach()) == 0.0
    heads = [*lat.present, *lat.future]
    assert all(bool((h(torch.randn(1, h[0][0].in_channels, 4, 4)) == 0).all()) for h in heads)


@torch.no_grad()
def test_kl_is_zero_when_future_equals_present():
    torch.manual_seed(0)
    lat = MultiScaleLatent(8, 6, 3, 4, 32).eval()
    randomize_distribution_heads(lat)
    pairs = [(p[0], f[0]) for p, f in zip(lat.present, lat.future)] + [
        (lat.present_global_conv, lat.future_global_conv)
    ]
    with torch.no_grad():
        for pres, fut in pairs:  # conv_bn_act on the features; the future one also sees the targets
            fut[0].weight.normal_()
            fut[0].weight[:, :8] = pres[0].weight
            fut[1].load_state_dict(pres[1].state_dict())
        for p, f in zip(lat.present, lat.future):
            f[1].load_state_dict(p[1].state_dict())
        lat.future_global.load_state_dict(lat.present_global.state_dict())
    zero = torch.zeros(2, 32, 256, 256)  # no future information: future == present at every pixel and scale
    _, kl = lat(_levels(2), zero)
    assert abs(float(kl.detach())) < 1e-6
    _, kl = lat(_levels(2), _targets(2, CHALLENGE))  # with information the future one moves away
    assert float(kl.detach()) > 1e-6


def test_sampling_in_training_mean_in_eval_and_missing_targets():
    torch.manual_seed(0)
    lat = MultiScaleLatent(8, 6, 3, 4, 32)
    randomize_distribution_heads(lat)
    xs, y = _levels(1), _targets(1, CHALLENGE)
    lat.train()
    a, kl = lat(xs, y)
    b, _ = lat(xs, y)
    assert kl.ndim == 0 and kl.detach().item() > 0
    assert not torch.allclose(a[0], b[0])  # sampled
    with pytest.raises(ValueError, match="needs the gt_vehicles_"):
        lat(xs, None)
    lat.eval()
    c, kl0 = lat(xs, None)
    d, kl1 = lat(xs, y)
    assert kl0.detach().item() == 0 and kl1.detach().item() > 0
    assert all(torch.equal(u, v) for u, v in zip(c, d))  # the present mean, targets or not


def test_downsampled_targets_are_area_averages():
    y = torch.rand(2, 32, 256, 256)
    sizes = [(128 // 2**i, 128 // 2**i) for i in range(6)]
    for got, size in zip(downsampled_targets(y, sizes), sizes):
        torch.testing.assert_close(got, F.interpolate(y, size=size, mode="area"), atol=1e-5, rtol=0)
    (odd,) = downsampled_targets(y, [(100, 100)])  # not a divisor: plain area interpolation
    assert torch.equal(odd, F.interpolate(y, size=(100, 100), mode="area"))


@torch.no_grad()
def test_posterior_mean_at_eval_uses_the_future_mean():
    torch.manual_seed(0)
    lat = MultiScaleLatent(8, 6, 3, 4, 32).eval()
    randomize_distribution_heads(lat)
    xs, y = _levels(1), _targets(1, CHALLENGE)
    present, _ = lat(xs, y)
    lat.posterior_mean_at_eval = True
    future, _ = lat(xs, y)
    again, _ = lat(xs, y)
    no_targets, _ = lat(xs, None)  # nothing to condition on: the present mean
    assert not torch.allclose(future[0], present[0])
    assert all(torch.equal(u, v) for u, v in zip(future, again))  # the mean, not a sample
    assert all(torch.equal(u, v) for u, v in zip(no_targets, present))


def test_training_samples_the_present_distribution_unless_asked_for_the_future():
    """Regression: sampling the future distribution let the decoder read the ground truth through the latents (eval
    AUC 0.88 with the present mean vs 0.98 with the future mean); by default training sees only the present one."""
    xs, y = _levels(1), _targets(1, CHALLENGE)
    other = torch.rand_like(y)
    for sample_from, reads_targets in (("present", False), ("future", True)):
        torch.manual_seed(0)
        lat = MultiScaleLatent(8, 6, 3, 4, 32, sample_from=sample_from).train()
        randomize_distribution_heads(lat)
        torch.manual_seed(1)
        a, kl_a = lat(xs, y)
        torch.manual_seed(1)
        b, kl_b = lat(xs, other)
        ka, kb = float(kl_a.detach()), float(kl_b.detach())
        assert ka > 0 and kb > 0 and ka != pytest.approx(kb)  # KL sees them
        same = all(torch.equal(u, v) for u, v in zip(a, b))
        assert same != reads_targets, sample_from
    with pytest.raises(ValueError, match="sample_from"):
        MultiScaleLatent(8, 6, 3, 4, 32, sample_from="posterior")


@torch.no_grad()
def test_kl_is_averaged_over_the_cropped_output_region_only():
    """Paper grid: the per-pixel KL averages the central 2/3 (the 80 m the loss and metrics see), not the margin."""
    from hope_model.model.aggregator import level_crops

    torch.manual_seed(0)
    reductions = [2, 4, 8, 16, 32, 64]
    crops = level_crops(PAPER, reductions)
    xs = [torch.randn(1, 8, 768 // r, 768 // r) for r in reductions]
    y = _targets(1, PAPER)
    full = MultiScaleLatent(8, 6, 3, 4, 32).eval()
    randomize_distribution_heads(full)
    cropped = MultiScaleLatent(8, 6, 3, 4, 32, crops=crops).eval()
    cropped.load_state_dict(full.state_dict())
    _, kl_full = full(xs, y)
    _, kl_crop = cropped(xs, y)
    # by hand: each level's KL map over its crop, and the global term, averaged equally
    ys = downsampled_targets(y, [x.shape[-2:] for x in xs])
    terms = []
    for i, (x, (a, b)) in enumerate(zip(xs, crops)):
        mu_p, ls_p = full.present[i](x).chunk(2, 1)
        mu_f, ls_f = full.future[i](torch.cat([x, ys[i]], 1)).chunk(2, 1)
        kl = gaussian_kl(mu_f, ls_f.clamp(-5, 5), mu_p, ls_p.clamp(-5, 5)).sum(1)
        terms.append(kl[:, a:b, a:b].mean())
    mu_p, ls_p = full.present_global(full.present_global_conv(xs[-1]).mean((2, 3))).chunk(2, 1)
    mu_f, ls_f = full.future_global(full.future_global_conv(torch.cat([xs[-1], ys[-1]], 1)).mean((2, 3))).chunk(2, 1)
    terms.append(gaussian_kl(mu_f, ls_f.clamp(-5, 5), mu_p, ls_p.clamp(-5, 5)).sum(1).mean())
    assert float(kl_crop) == pytest.approx(float(torch.stack(terms).mean()), rel=1e-5)
    assert float(kl_crop) != pytest.approx(float(kl_full), rel=1e-3)  # the margin did count before
    assert crops[0] == (64, 320) and crops[-1] == (2, 10)
    # on the challenge grid the crop is the whole map: nothing changes
    ch = MultiScaleLatent(8, 6, 3, 4, 32, crops=level_crops(CHALLENGE, reductions)).eval()
    ch.load_state_dict(full.state_dict())
    xs_c, y_c = _levels(1), _targets(1, CHALLENGE)
    assert float(ch(xs_c, y_c)[1]) == float(full(xs_c, y_c)[1])
    with pytest.raises(ValueError, match="one \\(start, stop\\) per level"):
        MultiScaleLatent(8, 6, 3, 4, 32, crops=crops[:2])
