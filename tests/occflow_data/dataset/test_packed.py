"""Packed rasters (non-zero entries only) decode to exactly the dense arrays, for every codec and channel layout."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.dataset import open_dataset
from occflow_data.format.blob import compress, decompress, unpack_blob
from occflow_data.format.arrays import encode_raster, pack_raster
from occflow_data.format.members import decode_members as decode_sample
from occflow_data.format.members import encode_values, tar_members
from occflow_data.format.packed_arrays import PackedRaster, PackedVoxels, is_raster_key
from occflow_data.format.read_plan import ReadPlan


def encode_sample(sample) -> dict[str, bytes]:
    return tar_members(encode_values(sample))

RASTER_KEYS = ("input_2d", "gt_vehicles_observed_occupancy", "gt_vehicles_occluded_occupancy",
               "gt_vehicles_flow_origin_occupancy", "gt_vehicles_flow")  # what packed=True packs (and the 3D input)


def _pack(a: np.ndarray, **kw) -> tuple[dict, PackedRaster]:
    header, parts = unpack_blob(encode_raster(a, **kw))
    return header, pack_raster(header, parts)


def _bits(a: np.ndarray) -> np.ndarray:
    return a.view(np.uint32)


def _adversarial(rng) -> np.ndarray:
    """[6, 40, 50] float32: a zero channel, a binary one, a palette pair, a float channel with -0.0 and NaN payloads."""
    a = np.zeros((6, 40, 50), np.float32)
    a[1] = rng.random((40, 50)) < 0.2
    ids = rng.integers(0, 4, (40, 50))
    a[2] = np.array([0, 1.5, -2.0, 3.25], np.float32)[ids]
    a[3] = np.array([0, 0.0, 7.0, -1e-30], np.float32)[ids]  # zero where channel 2 is not: a partly zero tuple
    a[4] = rng.normal(size=(40, 50)) * (rng.random((40, 50)) < 0.3)
    a[4, 0, :3] = [-0.0, np.nan, np.inf]
    a[4].view(np.uint32)[0, 4] = 0x7FC00123  # a NaN with a payload
    a[5, 7, 9] = 1.0
    return a


@pytest.mark.parametrize("groups", [None, [[0, 1], [2, 3], [4], [5]]])
def test_channels_first_raster_packs_exactly(groups):
    a = _adversarial(np.random.default_rng(0))
    header, p = _pack(a, channel_axis=0, groups=groups)
    codecs = {g["codec"] for g in header["groups"]}
    assert {"zeros", "palette", "sparse"} <= codecs or groups is not None
    assert p.shape == a.shape and p.dtype == np.float32 and p.index.dtype == np.int32
    assert len(np.unique(p.index)) == p.nnz  # each position at most once
    np.testing.assert_array_equal(_bits(p.dense()), _bits(a))
    # only the non-zero bit patterns are stored (sparse groups may add the zeros of partly zero tuples)
    assert p.nnz >= np.count_nonzero(_bits(a)) and p.nnz <= np.count_nonzero(_bits(a).reshape(6, -1).any(0)) * 6
    assert np.count_nonzero(_bits(p.values)) == np.count_nonzero(_bits(a))


def test_channels_last_and_single_channel_rasters_pack_exactly():
    rng = np.random.default_rng(1)
    flow = np.zeros((8, 30, 20, 2), np.float32)
    mask = rng.random((8, 30, 20)) < 0.1
    flow[mask] = rng.integers(-5, 5, (int(mask.sum()), 2))
    _, p = _pack(flow, channel_axis=-1)
    np.testing.assert_array_equal(_bits(p.dense()), _bits(flow))
    occ = (rng.random((8, 30, 20)) < 0.05).astype(np.float32)
    header, p = _pack(occ)
    assert header["groups"][0]["codec"] == "bits"
    assert p.nnz == np.count_nonzero(occ) and (p.values == 1.0).all()
    np.testing.assert_array_equal(p.dense(), occ)


def test_dense_into_a_given_buffer_and_refuses_a_wrong_one():
    a = _adversarial(np.random.default_rng(2))
    _, p = _pack(a, channel_axis=0)
    out = np.zeros_like(a)
    assert p.dense(out) is out
    np.testing.assert_array_equal(_bits(out), _bits(a))
    with pytest.raises(ValueError, match="does not fit"):
        p.dense(np.zeros((6, 40, 49), np.float32))


def test_realistic_sample_packs_to_a_few_per_cent(builders):
    from occflow_data.schema import PAPER

    s = builders.realistic_sample(PAPER, seed=3, num_agents=50)
    got = decode_sample(encode_sample(s), ReadPlan(packed=True))
    assert sorted(k for k in s if is_raster_key(k)) == sorted(RASTER_KEYS)
    for key in RASTER_KEYS:
        assert isinstance(got[key], PackedRaster)
        np.testing.assert_array_equal(_bits(got[key].dense()), _bits(s[key]))
    assert got["input_2d"].nbytes < 0.1 * s["input_2d"].nbytes  # the point of packing: a small hand-off
    assert isinstance(got["input_3d"], PackedVoxels)
    rest = {k: v for k, v in got.items() if k not in RASTER_KEYS and k != "input_3d"}
    rest["input_3d_coords"], rest["input_3d_feats"] = got["input_3d"].dense()
    builders.assert_same_sample({k: v for k, v in s.items() if k not in RASTER_KEYS}, rest)


def test_dataset_get_packed_equals_dense(dataset_dir):
    ds = open_dataset(dataset_dir)
    for i in range(len(ds)):
        dense, packed = ds[i], ds.get(i, packed=True)
        for key in RASTER_KEYS:
            np.testing.assert_array_equal(_bits(packed[key].dense()), _bits(dense[key]))
        assert packed["scenario_id"] == dense["scenario_id"]
    with pytest.raises(TypeError, match=r"packed is True or False, got \['input_2d'\]"):
        ds.get(0, packed=["input_2d"])  # the old key-list form is refused, not read as True


def test_corrupt_palette_id_map_is_refused():
    a = _adversarial(np.random.default_rng(3))[2:4]
    header, parts = unpack_blob(encode_raster(a, channel_axis=0, groups=[[0, 1]]))
    assert header["groups"][0]["codec"] == "palette"
    n = 40 * 50  # one uint8 id per pixel
    short = compress(np.frombuffer(decompress(parts[0], n), np.uint8)[:-1].copy())
    with pytest.raises(ValueError, match="part 0 declares 1999 bytes, expected 2000"):
        pack_raster(header, [short, parts[1]])


def test_voxel_codes_pack_to_five_bytes_per_voxel_and_back(builders):
    from occflow_data.schema import PAPER

    s = builders.realistic_sample(PAPER, seed=4, num_agents=30)
    members = encode_sample(s)
    got = decode_sample(members, ReadPlan(packed=True))
    assert "input_3d_coords" not in got and "input_3d_feats" not in got
    v = got["input_3d"]
    assert isinstance(v, PackedVoxels) and v.nnz == len(s["input_3d_coords"]) > 0
    assert v.index.dtype == np.int32 and v.codes.dtype == np.uint8 and v.nbytes == 5 * v.nnz
    assert (np.diff(v.index) > 0).all()  # ascending flat positions: SPEC order
    coords, feats = v.dense()
    np.testing.assert_array_equal(coords, s["input_3d_coords"])
    np.testing.assert_array_equal(_bits(feats), _bits(s["input_3d_feats"]))
    assert coords.dtype == np.int32 and feats.dtype == np.float32
    only = decode_sample(members, ReadPlan(columns=["input_3d_feats"], packed=True))
    assert list(only) == ["input_3d"]  # a 3D column asked for keeps its packed form


def test_a_voxel_table_is_never_packed(builders):
    from occflow_data.schema import CHALLENGE

    s = builders.arbitrary_float_sample(CHALLENGE, seed=2, arbitrary_3d=True)  # features not 0/1: a table
    got = decode_sample(encode_sample(s), ReadPlan(packed=True))
    assert "input_3d" not in got
    np.testing.assert_array_equal(got["input_3d_coords"], s["input_3d_coords"])
    np.testing.assert_array_equal(_bits(got["input_3d_feats"]), _bits(s["input_3d_feats"]))
