from __future__ import annotations

import itertools

import pytest
import torch
from torch import nn

from hope_model.model.sparse import (
    DenseVolume,
    SparseBatchNorm,
    SparseConv3d,
    SubMConv3d,
    dense_volume_from_coords,
)

SHAPE = (4, 5, 6)  # T, H, W


def _tiny_volume(seed: int = 0, batch: int = 2, channels: int = 3, active: int = 14):
    g = torch.Generator().manual_seed(seed)
    t, h, w = SHAPE
    coords = []
    for b in range(batch):
        flat = torch.randperm(t * h * w, generator=g)[:active]
        coords.append(torch.stack([torch.full_like(flat, b), flat // (h * w), flat // w % h, flat % w], 1))
    coords = torch.cat(coords)
    feats = torch.randn(coords.shape[0], channels, generator=g)
    return coords, feats, dense_volume_from_coords(coords, feats, batch, SHAPE)


def _naive_conv(coords, feats, weight, bias, stride, padding, out_shape, submanifold):
    """Loops over active sites: out[site] = bias + sum_k W[k] x[site * stride - padding + k] over active inputs."""
    kt, kh, kw = weight.shape[1:4]
    inputs = {tuple(c.tolist()): f for c, f in zip(coords, feats)}
    if submanifold:
        out_sites = list(inputs)
    else:
        out_sites = set()
        for b, t, r, c in inputs:
            for dt, dr, dc in itertools.product(range(kt), range(kh), range(kw)):
                o = [(v + padding[i] - d) for i, (v, d) in enumerate(((t, dt), (r, dr), (c, dc)))]
                if all(o[i] % stride[i] == 0 and 0 <= o[i] // stride[i] < out_shape[i] for i in range(3)):
                    out_sites.add((b, *(o[i] // stride[i] for i in range(3))))
    out = {}
    for b, t, r, c in out_sites:
        acc = bias.clone()
        for dt, dr, dc in itertools.product(range(kt), range(kh), range(kw)):
            src = (b, t * stride[0] - padding[0] + dt, r * stride[1] - padding[1] + dr, c * stride[2] - padding[2] + dc)
            if src in inputs:
                acc += weight[:, dt, dr, dc, :] @ inputs[src]
        out[(b, t, r, c)] = acc
    return out


def _as_dict(vol: DenseVolume) -> dict:
    return {tuple(i.tolist()): f for i, f in zip(vol.active_indices(), vol.active_features())}


def test_volume_from_coords_scatters_and_masks():
    coords, feats, vol = _tiny_volume()
    assert vol.features.shape == (2, 3, *SHAPE) and vol.num_active == 28
    b, t, r, c = coords[5].tolist()
    assert torch.equal(vol.features[b, :, t, r, c], feats[5])
    assert float(vol.features.abs().sum()) == pytest.approx(float(feats.abs().sum()), rel=1e-6)
    with pytest.raises(ValueError, match="out of range"):
        dense_volume_from_coords(torch.tensor([[0, 4, 0, 0]]), torch.ones(1, 3), 1, SHAPE)


@torch.no_grad()
def test_submanifold_matches_naive_reference():
    coords, feats, vol = _tiny_volume()
    conv = SubMConv3d(3, 5, 3)
    out = conv(vol)
    assert torch.equal(out.mask, vol.mask)
    assert bool((out.features * ~out.mask).abs().sum() == 0)  # inactive sites stay exactly zero
    ref = _naive_conv(coords, feats, conv.weight, conv.bias, (1, 1, 1), (1, 1, 1), SHAPE, True)
    got = _as_dict(out)
    assert set(got) == set(ref)
    for site, value in ref.items():
        torch.testing.assert_close(got[site], value, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("stride", [(1, 2, 2), (2, 2, 2)])
@torch.no_grad()
def test_strided_sparse_conv_matches_naive_reference(stride):
    coords, feats, vol = _tiny_volume(seed=1)
    conv = SparseConv3d(3, 4, 3, stride, 1)
    out = conv(vol)
    out_shape = out.spatial_shape
    assert out_shape == tuple((s + 2 - 3) // st + 1 for s, st in zip(SHAPE, stride))
    ref = _naive_conv(coords, feats, conv.weight, conv.bias, stride, (1, 1, 1), out_shape, False)
    got = _as_dict(out)
    assert set(got) == set(ref)  # active where any input of the receptive field is active
    for site, value in ref.items():
        torch.testing.assert_close(got[site], value, atol=1e-5, rtol=1e-5)
    assert bool((out.features * ~out.mask).abs().sum() == 0)


def test_sparse_batch_norm_is_batchnorm1d_of_active_features():
    coords, feats, vol = _tiny_volume(seed=2)
    bn = SparseBatchNorm(3)
    ref = nn.BatchNorm1d(3)
    with torch.no_grad():
        bn.weight.copy_(torch.tensor([1.5, 0.5, 2.0]))
        bn.bias.copy_(torch.tensor([0.1, -0.2, 0.3]))
    ref.load_state_dict(bn.state_dict())
    out = bn(vol)
    torch.testing.assert_close(out.active_features(), ref(vol.active_features()))
    torch.testing.assert_close(bn.running_mean, ref.running_mean)
    assert bool((out.features * ~out.mask).abs().sum() == 0)
    bn.eval(), ref.eval()
    torch.testing.assert_close(bn(vol).active_features(), ref(vol.active_features()))


def test_gradients_reach_weights_and_features():
    coords, feats, _ = _tiny_volume(seed=3)
    feats.requires_grad_(True)
    vol = dense_volume_from_coords(coords, feats, 2, SHAPE)
    conv = SparseConv3d(3, 2, 3, (2, 2, 2), 1)
    conv(SubMConv3d(3, 3)(vol)).features.sum().backward()
    assert feats.grad is not None and bool(feats.grad.abs().sum() > 0)
    assert conv.weight.grad.shape == (2, 3, 3, 3, 3)


def test_batch_norm_under_bf16_autocast_keeps_float32_statistics():
    """Regression: under bf16 autocast the conv gives bf16 features; the running-statistics update (float32
    buffers) failed with 'expected dtype float for `end`'. The statistics are taken in float32, as nn.BatchNorm's."""
    from hope_model.model.sparse import SparseBatchNorm, SubMConv3d, dense_volume_from_coords

    torch.manual_seed(0)
    coords = torch.tensor([[0, 0, 1, 1], [0, 1, 2, 2], [0, 2, 3, 0], [0, 3, 0, 3]])
    feats = torch.randn(4, 3)
    conv, bn = SubMConv3d(3, 4, 3), SparseBatchNorm(4)
    ref_bn = SparseBatchNorm(4)
    vol = dense_volume_from_coords(coords, feats, 1, (4, 4, 4))
    y = conv(vol)
    y = type(y)(y.features.to(torch.bfloat16), y.mask)  # what an autocast conv hands on (CUDA: bf16 conv3d)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = bn(y)
    assert out.features.dtype == torch.float32 and bn.running_mean.dtype == torch.float32
    ref = ref_bn(type(y)(y.features.float(), y.mask))  # the same bf16 features, normalised in float32
    assert torch.equal(out.features, ref.features) and torch.equal(bn.running_var, ref_bn.running_var)
