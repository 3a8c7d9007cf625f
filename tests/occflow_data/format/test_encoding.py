import json

import numpy as np
import pytest

from occflow_data.errors import ShardError
from occflow_data.schema import CHALLENGE, PAPER, check_sample
from occflow_data.format.blob import compress, pack_blob, unpack_blob
from occflow_data.format.arrays import encode_input_3d, members_for
from occflow_data.format.members import decode_members as decode_sample
from occflow_data.format.members import encode_values, tar_members
from occflow_data.format.read_plan import ReadPlan

INPUT_3D_MEMBER = "input_3d.ofb"


def encode_sample(sample) -> dict[str, bytes]:
    """A sample's webdataset members (the .ofb blobs are the zarr chunks too)."""
    return tar_members(encode_values(sample))


def _header(blob: bytes) -> dict:
    return unpack_blob(blob)[0]


def test_realistic_paper_sample_roundtrips_exactly_and_compactly(builders):
    s = builders.realistic_sample(PAPER, seed=3, num_agents=50)
    check_sample(s, PAPER)
    members = encode_sample(s)
    assert list(members) == [
        "scenario_id.json", "sdc_pose.npy", "input_2d.ofb", INPUT_3D_MEMBER,
        "gt_vehicles_flow.ofb", "gt_vehicles_flow_origin_occupancy.ofb",
        "gt_vehicles_observed_occupancy.ofb", "gt_vehicles_occluded_occupancy.ofb",
    ]
    builders.assert_same_sample(s, decode_sample(members))
    total = sum(map(len, members.values()))
    assert total <= 0.35e6, total  # the size target for a paper-preset sample (2D + 3D + vehicle GT)
    h2d = _header(members["input_2d.ofb"])
    codecs = {g["rows"][0]: g["codec"] for g in h2d["groups"]}
    assert codecs[22] == "palette" and codecs[66] == "palette"  # attributes piecewise constant over footprints
    assert _header(members[INPUT_3D_MEMBER])["kind"] == "voxel_planes"
    assert _header(members["gt_vehicles_observed_occupancy.ofb"])["groups"][0]["codec"] == "bits"


def test_arbitrary_floats_roundtrip_exactly(builders):
    s = builders.arbitrary_float_sample(CHALLENGE, seed=2, arbitrary_3d=True)
    members = encode_sample(s)
    builders.assert_same_sample(s, decode_sample(members))
    assert _header(members[INPUT_3D_MEMBER])["kind"] == "voxel_table"  # features are not 0/1
    occ = _header(members["gt_vehicles_observed_occupancy.ofb"])["groups"][0]["codec"]
    assert occ in ("palette", "sparse")


def test_empty_sample_roundtrips(builders):
    s = builders.tiny_edge_sample(CHALLENGE)
    members = encode_sample(s)
    builders.assert_same_sample(s, decode_sample(members))
    assert all(g["codec"] == "zeros" for g in _header(members["input_2d.ofb"])["groups"])


def _voxels():
    coords = np.array([[0, 1, 1], [0, 2, 3], [1, 1, 1], [1, 2, 3], [1, 4, 0]], np.int32)
    feats = np.zeros((5, 6), np.float32)
    feats[[0, 2], 3] = 1  # a lane pixel, repeated at t = 0, 1
    feats[[1, 3], 4] = 1  # an edge pixel, repeated
    feats[4, 0] = 1  # a vehicle at t = 1
    feats[1, 1] = 1  # a pedestrian on the edge at t = 0
    return coords, feats


def _roundtrip_3d(coords, feats):
    blob = encode_input_3d(coords, feats)
    got = decode_sample({INPUT_3D_MEMBER: blob})
    assert got["input_3d_coords"].dtype == coords.dtype and got["input_3d_feats"].dtype == feats.dtype
    np.testing.assert_array_equal(got["input_3d_coords"], coords)
    np.testing.assert_array_equal(got["input_3d_feats"].view(np.uint8), feats.view(np.uint8))
    return _header(blob)["kind"]


def test_3d_road_stored_once_when_repeated():
    assert _roundtrip_3d(*_voxels()) == "voxel_planes"


@pytest.mark.parametrize(
    "break_it",
    [
        lambda c, f: (c[::-1].copy(), f[::-1].copy()),  # not sorted
        lambda c, f: (c, np.where(np.arange(5)[:, None] == 2, 0, f).astype(np.float32)),  # road missing at t=1
        lambda c, f: (
            np.concatenate([c, [[2, 0, 0]]]).astype(np.int32),
            np.concatenate([f, np.zeros((1, 6))]).astype(np.float32),
        ),  # all-zero voxel
        lambda c, f: (c, f * np.float32(0.5)),  # not binary
        lambda c, f: (np.concatenate([c, c[:1]]).astype(np.int32), np.concatenate([f, f[:1]])),  # duplicate voxel
    ],
)
def test_3d_falls_back_to_exact_tables(break_it):
    coords, feats = break_it(*_voxels())
    assert _roundtrip_3d(coords, feats) == "voxel_table"


def test_columns_decode_only_their_members(builders):
    s = builders.realistic_sample(CHALLENGE, seed=1, num_agents=5)
    members = encode_sample(s)
    assert members_for(members, ["input_3d_feats"]) == [INPUT_3D_MEMBER]
    got = decode_sample(members, ReadPlan(columns=["gt_vehicles_flow", "input_3d_feats", "scenario_id"]))
    assert sorted(got) == ["gt_vehicles_flow", "input_3d_feats", "scenario_id"]
    np.testing.assert_array_equal(got["gt_vehicles_flow"], s["gt_vehicles_flow"])
    with pytest.raises(ValueError, match="unknown columns.*nope"):
        decode_sample(members, ReadPlan(columns=["nope"]))


def test_extra_keys_and_dtypes_are_kept():
    s = {"scenario_id": "x", "weights": np.arange(6, dtype=np.int16).reshape(2, 3), "score": 0.5,
         "mask": np.array([True, False]), "f4": np.linspace(0, 1, 7, dtype=np.float32)}
    got = decode_sample(encode_sample(s))
    assert got["score"] == 0.5 and got["scenario_id"] == "x"
    for k in ("weights", "mask", "f4"):
        assert got[k].dtype == s[k].dtype
        np.testing.assert_array_equal(got[k], s[k])


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="must not contain"):
        encode_sample({"a.b": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="sdc_pose must be float64"):
        encode_sample({"sdc_pose": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="object array"):
        encode_sample({"o": np.array([{}, None], dtype=object)})
    with pytest.raises(ValueError, match="lacks"):
        encode_sample({"input_3d_coords": np.zeros((0, 3), np.int32)})


def test_corrupt_member_is_a_named_shard_error(builders):
    members = encode_sample(builders.tiny_edge_sample(CHALLENGE))
    blob = bytearray(members["gt_vehicles_flow.ofb"])
    blob[0] ^= 0xFF
    with pytest.raises(ShardError, match="gt_vehicles_flow.ofb.*not an occflow v2 blob"):
        decode_sample({"gt_vehicles_flow.ofb": bytes(blob)}, where="x.tar: sample 0")
    head = json.loads(bytes(blob[8 : 8 + int.from_bytes(blob[4:8], "little")]))
    assert head["kind"] == "raster"


def test_decode_into_given_zeroed_buffers(builders):
    s = builders.realistic_sample(PAPER, seed=5, num_agents=20)
    members = encode_sample(s)
    batch = np.zeros((2, *s["input_2d"].shape), np.float32)
    flow = np.zeros_like(s["gt_vehicles_flow"])
    got = decode_sample(members, out={"input_2d": batch[1], "gt_vehicles_flow": flow})
    assert np.shares_memory(got["input_2d"], batch)
    assert np.shares_memory(got["gt_vehicles_flow"], flow)
    builders.assert_same_sample(s, got)
    assert batch[1].tobytes() == s["input_2d"].tobytes() and not batch[0].any()
    with pytest.raises(ShardError, match="input_2d.ofb.*does not fit"):
        decode_sample(members, out={"input_2d": np.zeros((98, 4, 4), np.float32)})
    with pytest.raises(ShardError, match="does not fit"):
        decode_sample(members, out={"input_2d": np.zeros(s["input_2d"].shape, np.float64)})


def test_voxel_planes_of_another_size_are_refused_before_inflating():
    coords = np.array([[0, 0, 1], [1, 0, 1]], np.int32)
    feats = np.array([[1, 0, 0, 1, 0, 0], [0, 0, 0, 1, 0, 0]], np.float32)
    blob = encode_input_3d(coords, feats)
    header, parts = unpack_blob(blob)
    assert header["kind"] == "voxel_planes" and (header["t"], header["h"], header["w"]) == (2, 2, 2)
    got = decode_sample({INPUT_3D_MEMBER: blob})
    np.testing.assert_array_equal(got["input_3d_coords"], coords)
    np.testing.assert_array_equal(got["input_3d_feats"], feats)
    # a header claiming a bigger grid than its frames hold: refused from the frame's declared size
    bad = pack_blob(
        {**{k: v for k, v in header.items() if k != "parts"}, "h": 400, "w": 400}, [bytes(p) for p in parts]
    )
    with pytest.raises(ShardError, match="declares .* bytes, expected"):
        decode_sample({INPUT_3D_MEMBER: bad})
    # a frame that declares more than the grid needs: refused before decompressing
    big = pack_blob(
        {k: v for k, v in header.items() if k != "parts"}, [compress(np.zeros(1 << 20, np.uint8)), bytes(parts[1])]
    )
    with pytest.raises(ShardError, match="part 0 declares 1048576 bytes, expected 6"):  # 6 planes of 1 byte
        decode_sample({INPUT_3D_MEMBER: big})


@pytest.mark.parametrize("density", [0.02, 0.9])
@pytest.mark.parametrize("window", [32 << 20, 2048])
def test_voxel_codes_are_the_same_in_windows_sparse_or_dense(monkeypatch, density, window):
    """The 3D input decodes in windows of pixels (bounded temporaries), each gathered at its voxels or, where most
    pixels hold one, unpacked plane by plane: the same codes either way, for grids that are not multiples of 8."""
    import occflow_data.format.arrays as enc

    monkeypatch.setattr(enc, "VOXEL_WINDOW_BYTES", window)
    rng = np.random.default_rng(3)
    for size in (61, 200):
        codes = ((rng.random((11, size, size)) < density) * rng.integers(1, 8, (11, size, size))).astype(np.uint8)
        codes |= ((rng.random((size, size)) < density) * rng.integers(0, 8, (size, size)) << 3).astype(np.uint8)
        coords = np.argwhere(codes).astype(np.int32)
        feats = ((codes[tuple(coords.T)][:, None] >> np.arange(6)) & 1).astype(np.float32)
        header, parts = unpack_blob(encode_input_3d(coords, feats, size=size))
        assert header["kind"] == "voxel_planes"
        np.testing.assert_array_equal(enc.voxel_codes(header, parts), codes)
        got_coords, got_feats = enc.decode_voxels(header, parts)
        np.testing.assert_array_equal(got_coords, coords)
        np.testing.assert_array_equal(got_feats, feats)
