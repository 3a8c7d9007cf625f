"""float32 sin/cos bit-exactly as TensorFlow's CPU kernels compute them (the reference ground truth runs on them).

TensorFlow evaluates `tf.sin`/`tf.cos` on float32 with Eigen: whole SIMD packets go through Eigen's
`psincos_float` (a float32 Cody-Waite reduction and minimax polynomials), while elements that do not fill a packet
(e.g. a tensor of one element, like the SDC rotation angle) go through `std::sin(float)`, i.e. glibc's `sinf`/`cosf`
(a double-precision evaluation rounded to float). numpy's own float32 sin/cos agree with neither everywhere: they
differ from Eigen's on about 5% of angles and from glibc's on about 15%, by one ulp. These ports reproduce both paths
as TensorFlow's x86-64 pip wheels run them (no FMA in Eigen; glibc >= 2.28 without TOINT_INTRINSICS), checked bit
for bit against TF 2.13.1 (tests/fixtures/gt/tf_sincos.npz); other builds (aarch64, FMA-enabled) may differ by an ulp.
"""

from __future__ import annotations

import numpy as np

_F = np.float32

# Eigen psincos_float (GenericPacketMathFunctions.h), the branch without a true FMA (TF's x86 wheels are built so).
_EIGEN_2_OVER_PI = _F(0.636619746685028076171875)
_EIGEN_ROUNDING_MAGIC = _F(12582912.0)  # 1.5 * 2^23
_EIGEN_PIO2_SPLIT = tuple(
    _F(c)
    for c in (
        -1.5703125,
        -0.000483989715576171875,
        1.62865035235881805419921875e-07,
        5.5644315544167710640977020375430583953857421875e-11,
    )
)
_EIGEN_COS_POLY = tuple(
    _F(c)
    for c in (
        2.4372266125283204019069671630859375e-05,
        -0.00138865201734006404876708984375,
        0.041666619479656219482421875,
        -0.5,
        1.0,
    )
)
_EIGEN_SIN_POLY = tuple(
    _F(c)
    for c in (
        -0.0001959234114083702898469196984621021329076029360294342041015625,
        0.0083326873655616851693794799871284340042620897293090820312500000,
        -0.1666666203982298255503735617821803316473960876464843750000000000,
    )
)
# Above this |x| Eigen switches to an exact (Payne-Hanek) reduction that is not ported; yaws never get there.
_EIGEN_MAX_ABS = 18838.0
_SIGN_MASK = np.uint32(0x80000000)


def eigen_sincos_f32(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sin and cos of float32 `x` as Eigen's vectorized kernel (TF's `tf.sin`/`tf.cos` on full packets) computes them.

    Args:
        x: angles in radians, any shape; cast to float32; |x| must stay below 18838.
    Returns:
        (sin, cos), float32 arrays of x's shape.
    """
    x_in = np.asarray(x, dtype=_F)
    if x_in.size and not np.all(np.abs(x_in) < _EIGEN_MAX_ABS):
        raise ValueError(f"eigen_sincos_f32 handles |x| < {_EIGEN_MAX_ABS}, got max |x| = {np.max(np.abs(x_in))}")
    r = np.abs(x_in)
    y_round = r * _EIGEN_2_OVER_PI + _EIGEN_ROUNDING_MAGIC
    quadrant = y_round.view(np.int32)  # the low mantissa bits hold round(|x| * 2/pi)
    y = y_round - _EIGEN_ROUNDING_MAGIC
    for c in _EIGEN_PIO2_SPLIT:
        r = y * c + r
    r2 = r * r
    cos_poly = np.full_like(r, _EIGEN_COS_POLY[0])
    for c in _EIGEN_COS_POLY[1:]:
        cos_poly = cos_poly * r2 + c
    sin_poly = np.full_like(r, _EIGEN_SIN_POLY[0])
    for c in _EIGEN_SIN_POLY[1:]:
        sin_poly = sin_poly * r2 + c
    sin_poly = (sin_poly * r2) * r + r
    even = (quadrant & 1) == 0
    q = quadrant.view(np.uint32)
    sin_sign = (x_in.view(np.uint32) ^ (q << np.uint32(30))) & _SIGN_MASK
    cos_sign = ((q + np.uint32(1)) << np.uint32(30)) & _SIGN_MASK
    s = (np.where(even, sin_poly, cos_poly).view(np.uint32) ^ sin_sign).view(_F)
    c = (np.where(even, cos_poly, sin_poly).view(np.uint32) ^ cos_sign).view(_F)
    return s, c


# glibc sinf/cosf (sysdeps/ieee754/flt-32, from ARM optimized-routines), x86-64 build (no TOINT_INTRINSICS).
_GLIBC_HPI_INV = float.fromhex("0x1.45F306DC9C883p+23")  # 2/pi * 2^24
_GLIBC_HPI = float.fromhex("0x1.921FB54442D18p0")
_GLIBC_SIGN = (1.0, -1.0, -1.0, 1.0)
_GLIBC_C = tuple(float.fromhex(h) for h in ("0x1p0", "-0x1.ffffffd0c621cp-2", "0x1.55553e1068f19p-5",
                                            "-0x1.6c087e89a359dp-10", "0x1.99343027bf8c3p-16"))
_GLIBC_S = tuple(float.fromhex(h) for h in ("-0x1.555545995a603p-3", "0x1.1107605230bc4p-7", "-0x1.994eb3774cf24p-13"))
_ABSTOP12_PIO4 = 0x3F4  # abstop12(float(pi/4))
_ABSTOP12_TINY = 0x398  # abstop12(0x1p-12f)
_ABSTOP12_120 = 0x42F  # abstop12(120.0f)


def _abstop12(v: np.float32) -> int:
    return (int(np.asarray(v, _F).view(np.uint32)) >> 20) & 0x7FF


def _glibc_poly(x: float, x2: float, negate_cos: bool, n: int) -> np.float32:
    c0, c1, c2, c3, c4 = (-c for c in _GLIBC_C) if negate_cos else _GLIBC_C
    s1, s2, s3 = _GLIBC_S
    if n & 1 == 0:
        x3 = x * x2
        t = s2 + x2 * s3
        x7 = x3 * x2
        s = x + x3 * s1
        return _F(s + x7 * t)
    x4 = x2 * x2
    t2 = c3 + x2 * c4
    t1 = c0 + x2 * c1
    x6 = x4 * x2
    c = t1 + x4 * c2
    return _F(c + x6 * t2)


def _glibc_reduce(x: float) -> tuple[float, int]:
    r = x * _GLIBC_HPI_INV
    n = (int(r) + 0x800000) >> 24  # C's (int32_t) truncates, then an arithmetic shift
    return x - n * _GLIBC_HPI, n


def glibc_sincos_f32(x: float) -> tuple[np.float32, np.float32]:
    """sin and cos of one float32 angle as glibc's sinf/cosf compute them (TF's kernel on a one-element tensor).

    Args:
        x: angle in radians (cast to float32); |x| must be below 120.
    Returns:
        (sin, cos) as np.float32.
    """
    xf = _F(x)
    top = _abstop12(xf)
    if not np.isfinite(xf) or top >= _ABSTOP12_120:
        raise ValueError(f"glibc_sincos_f32 handles finite |x| < 120, got {float(xf)!r}")
    xd = float(xf)
    if top < _ABSTOP12_PIO4:
        if top < _ABSTOP12_TINY:
            return xf, _F(1.0)
        x2 = xd * xd
        return _glibc_poly(xd, x2, False, 0), _glibc_poly(xd, x2, False, 1)
    r, n = _glibc_reduce(xd)
    r_signed = r * _GLIBC_SIGN[n & 3]
    negate = bool(n & 2)
    return _glibc_poly(r_signed, r * r, negate, n), _glibc_poly(r_signed, r * r, negate, n ^ 1)
