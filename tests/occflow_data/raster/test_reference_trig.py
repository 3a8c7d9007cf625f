"""TensorFlow-exact float32 sin/cos, against TF's own outputs (tests/fixtures/gt/tf_sincos.npz, made by
scripts/official/make_trig_vectors.py with TF 2.13.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from occflow_data.raster.frames import SdcFrame, world_to_sdc_f32
from occflow_data.raster.reference_trig import eigen_sincos_f32, glibc_sincos_f32

VECTORS = Path(__file__).resolve().parents[2] / "fixtures" / "gt" / "tf_sincos.npz"


@pytest.fixture(scope="module")
def tf_vectors() -> dict[str, np.ndarray]:
    with np.load(VECTORS) as f:
        return {k: f[k] for k in f.files}


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, np.float32).view(np.uint32)


def test_eigen_port_is_bit_exact_with_tf_packet_kernel(tf_vectors) -> None:
    s, c = eigen_sincos_f32(tf_vectors["angles"])
    np.testing.assert_array_equal(_bits(s), _bits(tf_vectors["tf_packet_sin"]))
    np.testing.assert_array_equal(_bits(c), _bits(tf_vectors["tf_packet_cos"]))
    # numpy's float32 sin/cos are not: the vectors do tell the implementations apart.
    ns = np.sin(tf_vectors["angles"])
    assert np.count_nonzero(_bits(ns) != _bits(tf_vectors["tf_packet_sin"])) > 40


def test_glibc_port_is_bit_exact_with_tf_one_element_kernel(tf_vectors) -> None:
    got = np.array([glibc_sincos_f32(a) for a in tf_vectors["scalar_angles"]], np.float32)
    np.testing.assert_array_equal(_bits(got[:, 0]), _bits(tf_vectors["tf_scalar_sin"]))
    np.testing.assert_array_equal(_bits(got[:, 1]), _bits(tf_vectors["tf_scalar_cos"]))
    # One-element tensors take another path than packets, with other results on some angles.
    assert np.count_nonzero(_bits(tf_vectors["tf_scalar_sin"]) != _bits(tf_vectors["tf_packet_sin"][:1024])) > 40


def test_ports_stay_within_two_ulp_of_the_true_values() -> None:
    x = np.linspace(-8.0, 8.0, 20001, dtype=np.float32)
    true_s, true_c = np.sin(x.astype(np.float64)), np.cos(x.astype(np.float64))
    s, c = eigen_sincos_f32(x)
    two_ulp = lambda v: 2 * np.maximum(np.spacing(np.abs(np.float32(v))), np.spacing(np.float32(1e-7)))  # noqa: E731
    assert np.all(np.abs(s - true_s) <= two_ulp(true_s))
    assert np.all(np.abs(c - true_c) <= two_ulp(true_c))
    for a in x[::500]:
        gs, gc = glibc_sincos_f32(a)
        assert abs(gs - np.sin(np.float64(a))) <= np.spacing(np.float32(abs(gs))) + 1e-12
        assert abs(gc - np.cos(np.float64(a))) <= np.spacing(np.float32(abs(gc))) + 1e-12


def test_special_angles() -> None:
    s, c = eigen_sincos_f32(np.array([0.0, -0.0, np.float32(np.pi / 2)], np.float32))
    assert s[0] == 0 and c[0] == 1 and np.signbit(s[1]) and c[1] == 1
    assert s[2] == 1 and abs(c[2]) < 1e-7
    assert glibc_sincos_f32(0.0) == (0.0, 1.0)
    assert glibc_sincos_f32(np.float32(1e-5)) == (np.float32(1e-5), 1.0)
    with pytest.raises(ValueError, match="120"):
        glibc_sincos_f32(200.0)
    with pytest.raises(ValueError, match="18838"):
        eigen_sincos_f32(np.array([1e5], np.float32))


def test_world_to_sdc_f32_rotates_with_the_reference_angle_and_order() -> None:
    frame = SdcFrame(x=100.0, y=-50.0, z=0.0, yaw=0.3)
    x = np.array([110.0, 90.0, 100.0], np.float64)
    y = np.array([-50.0, -40.0, -50.0], np.float64)
    xs, ys = world_to_sdc_f32(frame, x, y)
    assert xs.dtype == ys.dtype == np.float32
    a = np.float32(np.float32(np.pi / 2) - np.float32(0.3))
    s, c = glibc_sincos_f32(a)
    dx, dy = np.float32(x) - np.float32(100.0), np.float32(y) - np.float32(-50.0)
    np.testing.assert_array_equal(xs, c * dx - s * dy)
    np.testing.assert_array_equal(ys, s * dx + c * dy)
    # The SDC faces up: a point 10 m along its heading is 10 m ahead (+y'), none sideways.
    ahead_x, ahead_y = 100.0 + 10 * np.cos(0.3), -50.0 + 10 * np.sin(0.3)
    xa, ya = world_to_sdc_f32(frame, np.array([ahead_x]), np.array([ahead_y]))
    assert abs(xa[0]) < 1e-5 and abs(ya[0] - 10.0) < 1e-5
    assert xs[2] == 0 and ys[2] == 0
