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
        assert hashlib.sha256(np.ascontiguousarray(got).tobytes()).hexdigest() == official["cases"][name]["warp_sha256"], name
