"""The official flow warp: bilinear, pixel centres at integers, zeros outside the grid."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.metrics import warp_flow_origin


def _flow(h: int, w: int, dx: float, dy: float) -> np.ndarray:
    f = np.zeros((h, w, 2), np.float32)
    f[..., 0], f[..., 1] = dx, dy
    return f


def test_zero_flow_is_identity():
    o = np.random.default_rng(0).random((2, 6, 7)).astype(np.float32)
    np.testing.assert_array_equal(warp_flow_origin(o, np.zeros(o.shape + (2,), np.float32)), o)


def test_integer_flow_shifts_with_zero_fill():
    o = np.arange(30, dtype=np.float32).reshape(5, 6)
    got = warp_flow_origin(o, _flow(5, 6, 2.0, -1.0))  # cell (r, c) reads (r - 1, c + 2)
    want = np.zeros_like(o)
    want[1:, :4] = o[:-1, 2:]
    np.testing.assert_array_equal(got, want)


def test_bilinear_between_cells_and_at_the_border():
    o = np.zeros((4, 4), np.float32)
    o[1, 0], o[1, 1], o[2, 1] = 1.0, 3.0, 5.0
    f = np.zeros((4, 4, 2), np.float32)
    f[1, 0] = (0.25, 0.0)     # (1, 0.25): 0.75 * 1 + 0.25 * 3
    f[1, 1] = (0.0, 0.5)      # (1.5, 1): 0.5 * 3 + 0.5 * 5
    f[0, 0] = (-0.5, 1.0)     # (1, -0.5): half of O[1, 0], half of the zero outside
    f[3, 3] = (-2.5, -1.5)    # (1.5, 0.5): mean of O[1:3, 0:2]
    f[2, 2] = (-1000.0, 0.0)  # far outside
    got = warp_flow_origin(o, f)
    assert got[1, 0] == pytest.approx(1.5)
    assert got[1, 1] == pytest.approx(4.0)
    assert got[0, 0] == pytest.approx(0.5)
    assert got[3, 3] == pytest.approx((1.0 + 3.0 + 0.0 + 5.0) / 4)
    assert got[2, 2] == 0.0


@pytest.mark.parametrize("target", [-1.0, -1.5, 4.0, 4.5, 1e6, -1e6])
def test_samples_beyond_the_border_read_zero(target):
    o = np.ones((4, 4), np.float32)
    cols = np.arange(4, dtype=np.float32)
    f = np.zeros((4, 4, 2), np.float32)
    f[..., 0] = target - cols[None, :]
    np.testing.assert_array_equal(warp_flow_origin(o, f), np.zeros_like(o))


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match="flow must have shape"):
        warp_flow_origin(np.zeros((4, 4), np.float32), np.zeros((4, 4), np.float32))


def test_bit_identical_to_the_official_warp(official, built_scenes):
    """sha256 of the official `_flow_warp` output (float32 [8, H, W]) on every fixture scene, incl. flow_outside."""
    import hashlib

    for name, (true, pred) in built_scenes.items():
        got = warp_flow_origin(true["flow_origin_occupancy"], pred["flow"])
        assert got.dtype == np.float32
        assert (
            hashlib.sha256(np.ascontiguousarray(got).tobytes()).hexdigest() == official["cases"][name]["warp_sha256"]
        ), name


def _integral_flow(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Integer flows: most near the cell, some at and beyond every border, far away, huge and -0.0."""
    f = rng.integers(-4, 5, (h, w, 2)).astype(np.float32)
    f[0, :, 0] = -np.arange(w, dtype=np.float32) - 1  # samples column -1
    f[1, :, 0] = w - np.arange(w, dtype=np.float32)  # samples column w
    f[2, :, 1] = -3.0
    f[3, :5] = (1e30, -1e30)
    f[4, :5] = (2.0**40, 300.0)
    f[5, :] = -0.0
    return f


@pytest.mark.parametrize("seed", [0, 1])
def test_integral_flow_gather_is_bit_identical_to_the_formula(seed):
    from occflow_data.metrics.warp import warp_plane

    rng = np.random.default_rng(seed)
    h, w = 12, 17
    origin = (rng.random((h, w)) < 0.4).astype(np.float32) * rng.random((h, w), dtype=np.float32)
    origin[origin == 0] = rng.choice(np.array([0.0, -0.0], np.float32), int((origin == 0).sum()))
    flow = _integral_flow(rng, h, w)
    dx, dy = np.ascontiguousarray(flow[..., 0]), np.ascontiguousarray(flow[..., 1])
    gather = warp_plane(origin, dx, dy, np.empty((h, w), np.float32), integral=True)
    formula = warp_plane(origin, dx, dy, np.empty((h, w), np.float32), integral=False)
    assert gather.tobytes() == formula.tobytes()
    assert warp_flow_origin(origin, flow).tobytes() == formula.tobytes()  # detected as integral
    # where the sample lands inside the grid it is the origin cell itself
    r, c = 7, 9
    tr, tc = r + int(flow[r, c, 1]), c + int(flow[r, c, 0])
    assert gather[r, c] == (origin[tr, tc] if 0 <= tr < h and 0 <= tc < w else 0.0)
    assert (gather[3, :5] == 0).all() and (gather[4, :5] == 0).all()


def test_one_fractional_cell_takes_the_formula():
    from occflow_data.metrics.warp import warp_plane

    rng = np.random.default_rng(3)
    origin = rng.random((9, 11), dtype=np.float32)
    flow = _integral_flow(rng, 9, 11)
    flow[8, 10] = (0.5, 0.0)  # not on the sampled subset of the integrality check
    got = warp_flow_origin(origin, flow)
    dx, dy = np.ascontiguousarray(flow[..., 0]), np.ascontiguousarray(flow[..., 1])
    want = warp_plane(origin, dx, dy, np.empty((9, 11), np.float32), integral=False)
    assert got.tobytes() == want.tobytes()
    assert got[8, 10] == pytest.approx(0.5 * origin[8, 10])  # half of the cell, half of the zero outside


@pytest.mark.parametrize("name", ["blobs_0", "flow_outside", "random_dense"])
def test_sparse_and_dense_interpolation_agree_bit_for_bit(monkeypatch, built_scenes, name):
    import occflow_data.metrics.warp as warp

    true, pred = built_scenes[name]
    origin, flow = true["flow_origin_occupancy"][:3].copy(), pred["flow"][:3]
    origin[0, 5:9, 5:9] = -0.0  # zero corners of either sign come out +0 on both paths
    got = {}
    for fraction in (0.0, 1.0):  # every cell interpolated / only cells with a non-zero corner
        monkeypatch.setattr(warp, "_SPARSE_FRACTION", fraction)
        got[fraction] = warp.warp_flow_origin(origin, flow)
    assert got[0.0].tobytes() == got[1.0].tobytes()
    assert not np.signbit(got[1.0][got[1.0] == 0]).any()
