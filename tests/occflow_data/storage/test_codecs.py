import numpy as np
import pytest

from occflow_data.storage.codecs import ONE_BITS, compress, decode_group, decompress, encode_group


def _roundtrip(x: np.ndarray, **kw) -> tuple[dict, np.ndarray]:
    desc, parts = encode_group(x, **kw)
    out = np.zeros((x.shape[0] + 2, x.shape[1]), np.uint32)
    rows = list(range(1, x.shape[0] + 1))
    decode_group(desc, parts, out, rows)
    assert not out[0].any() and not out[-1].any()  # other rows untouched
    return desc, out[1:-1]


def _f32(a) -> np.ndarray:
    return np.asarray(a, np.float32).view(np.uint32)


def test_zeros_codec_has_no_parts():
    desc, parts = encode_group(np.zeros((3, 100), np.uint32))
    assert desc == {"codec": "zeros"} and parts == []


def test_binary_channels_are_bit_packed():
    rng = np.random.default_rng(0)
    x = _f32((rng.random((5, 4096)) < 0.1).astype(np.float32))
    desc, y = _roundtrip(x, codecs=("bits", "sparse"))
    assert desc["codec"] == "bits"
    np.testing.assert_array_equal(y, x)
    assert (y[x != 0] == ONE_BITS).all()


def test_negative_zero_is_not_binary():
    x = _f32([[0.0, 1.0, -0.0, 1.0]])
    desc, y = _roundtrip(x, codecs=("bits", "sparse"))
    assert desc["codec"] == "sparse"
    np.testing.assert_array_equal(y, x)  # -0.0 keeps its sign bit


def test_piecewise_constant_attributes_use_a_palette():
    ids = np.zeros((64, 64), np.int64)
    ids[5:15, 5:30] = 1
    ids[20:40, 10:20] = 2
    ids[30:35, 15:60] = 3  # overlaps agent 2
    values = np.array([[0, 0, 0], [1.5, -2.25, 3.0], [0.1, 0.0, 7.7], [np.pi, np.e, -1e-30]], np.float32)
    x = _f32(values[ids].reshape(-1, 3).T)
    desc, y = _roundtrip(x)
    assert desc["codec"] == "palette" and desc["k"] == 3 and desc["id_bytes"] == 1
    np.testing.assert_array_equal(y, x)


def test_palette_switches_to_uint16_ids_beyond_255_tuples():
    x = np.zeros((2, 1000), np.uint32)
    x[0, :600] = _f32(np.arange(1, 601))
    desc, y = _roundtrip(x, codecs=("palette",))
    assert desc["codec"] == "palette" and desc["k"] == 600 and desc["id_bytes"] == 2
    np.testing.assert_array_equal(y, x)


@pytest.mark.parametrize("codecs", [("sparse",), ("zeros", "bits", "palette", "sparse")])
def test_arbitrary_bits_survive(codecs):
    rng = np.random.default_rng(1)
    x = rng.integers(0, 2**32, (4, 3000), dtype=np.uint64).astype(np.uint32)
    x[:, rng.random(3000) < 0.7] = 0
    x[0, 1] = _f32(np.nan)
    x[1, 2] = np.uint32(0x7FC00001)  # NaN with a payload
    x[2, 3] = _f32(np.inf)
    desc, y = _roundtrip(x, codecs=codecs)
    assert desc["codec"] == "sparse" and desc["n"] == int(x.any(axis=0).sum())
    np.testing.assert_array_equal(y, x)


def test_smallest_candidate_wins():
    x = np.zeros((1, 10000), np.uint32)
    x[0, ::3] = ONE_BITS
    sizes = {c: sum(map(len, encode_group(x, codecs=(c,))[1])) for c in ("bits", "palette", "sparse")}
    desc, parts = encode_group(x)
    assert sum(map(len, parts)) == min(sizes.values())
    assert sizes[desc["codec"]] == min(sizes.values())


def test_compress_roundtrip_and_empty():
    assert compress(b"") == b"" and decompress(b"") == b""
    data = bytes(range(256)) * 100
    assert decompress(compress(data)) == data
    assert len(compress(data)) < len(data) / 10
