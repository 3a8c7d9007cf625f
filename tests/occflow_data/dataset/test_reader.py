import json
import pickle

import numpy as np
import pytest

from occflow_data import open_dataset as open_dataset_top
from occflow_data.errors import SchemaMismatchError, ShardError
from occflow_data.storage import iter_shard, write_shard
from occflow_data.dataset import open_dataset, read_dataset_metadata, read_manifest


def test_roundtrip_every_key_exactly(dataset_dir, builders, challenge_samples, fmt):
    ds = open_dataset(dataset_dir)
    assert len(ds) == 5 and ds.format == fmt
    assert ds.shards == [f"shards/t-{k}{'.zarr' if fmt == 'zarr' else '.tar'}" for k in range(3)]
    for expected, got in zip(challenge_samples, ds, strict=True):
        builders.assert_same_sample(expected, got)
    for i in (4, 0, 2, -1):
        builders.assert_same_sample(challenge_samples[i], ds[i])
    assert [s["scenario_id"] for s in ds[1:4]] == [s["scenario_id"] for s in challenge_samples[1:4]]
    with pytest.raises(IndexError):
        ds[5]


def test_top_level_open_dataset_and_columns(dataset_dir, challenge_samples):
    ds = open_dataset_top(dataset_dir, columns=["gt_vehicles_observed_occupancy", "scenario_id"])
    got = ds[3]
    assert sorted(got) == ["gt_vehicles_observed_occupancy", "scenario_id"]
    np.testing.assert_array_equal(
        got["gt_vehicles_observed_occupancy"], challenge_samples[3]["gt_vehicles_observed_occupancy"]
    )
    assert [s["scenario_id"] for s in ds] == [s["scenario_id"] for s in challenge_samples]
    with pytest.raises(ValueError, match="unknown columns"):
        open_dataset(dataset_dir, columns=["input_2d_typo"])


def test_pickles_without_open_handles(dataset_dir, challenge_samples, builders):
    ds = open_dataset(dataset_dir)
    ds[0]  # opens a shard
    clone = pickle.loads(pickle.dumps(ds))
    assert clone._handles == {}
    builders.assert_same_sample(challenge_samples[2], clone[2])


def test_manifest_rows(dataset_dir, challenge_samples, fmt):
    m = read_manifest(dataset_dir).to_pylist()
    assert [r["scenario_id"] for r in m] == [s["scenario_id"] for s in challenge_samples]
    r = m[2]
    assert (r["shard"], r["index_in_shard"], r["source_record"], r["source_offset"]) == (
        f"shards/t-1{'.zarr' if fmt == 'zarr' else '.tar'}", 0, 2, 200)
    assert r["num_voxels"] == len(challenge_samples[2]["input_3d_coords"])
    assert r["byte_size"] == sum(r["member_sizes"])
    assert m[4]["num_agents"] == 0 and m[0]["num_agents"] > 0
    if fmt == "webdataset":  # the recorded offsets are the tar members' data offsets
        raw = (dataset_dir / r["shard"]).read_bytes()
        name = r["member_names"][0]
        off, size = r["member_offsets"][0], r["member_sizes"][0]
        assert json.loads(raw[off : off + size]) == r["scenario_id"]
        assert raw[off - 512 : off - 512 + 100].rstrip(b"\0").decode() == f"{r['scenario_id']}.{name}"
    files = json.loads(r["shard_files"])
    assert all(f[0].startswith(r["shard"].split("/")[1]) for f in files)


def test_iter_shard_without_manifest(dataset_dir, challenge_samples, builders, fmt):
    suffix = ".zarr" if fmt == "zarr" else ".tar"
    got = list(iter_shard(dataset_dir / "shards" / f"t-0{suffix}"))
    assert len(got) == 2
    builders.assert_same_sample(challenge_samples[1], got[1])
    only = list(iter_shard(dataset_dir / "shards" / f"t-2{suffix}", columns=["scenario_id"]))
    assert only == [{"scenario_id": "empty"}]


def test_other_schema_version_is_refused(dataset_dir):
    meta = read_dataset_metadata(dataset_dir)
    meta["schema_version"] = 999
    (dataset_dir / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(SchemaMismatchError, match="schema version 999"):
        open_dataset(dataset_dir)


def test_missing_directory_parts_are_named(tmp_path):
    with pytest.raises(ShardError, match="metadata.json"):
        open_dataset(tmp_path)


def test_corrupt_member_read_names_shard_and_sample(dataset_dir, fmt):
    m = read_manifest(dataset_dir).to_pylist()[3]
    target = dataset_dir / m["member_files"][2]  # the tar, or the zarr shard file of input_2d
    off = m["member_offsets"][2] + 10
    raw = bytearray(target.read_bytes())
    raw[off] ^= 0x01
    target.write_bytes(bytes(raw))
    ds = open_dataset(dataset_dir)
    with pytest.raises(ShardError, match=r"t-1\..*sample 1.*input_2d.ofb.*CRC-32C"):
        ds[3]
    ds[2]  # the other sample of that shard is fine


def test_failed_write_leaves_nothing(tmp_path, challenge_samples, fmt):
    suffix = ".zarr" if fmt == "zarr" else ".tar"

    def items():
        yield challenge_samples[0], {}
        raise RuntimeError("rasterizer died")

    with pytest.raises(RuntimeError, match="died"):
        write_shard(fmt, tmp_path / "shards" / f"x{suffix}", items(), {})
    assert list((tmp_path / "shards").iterdir()) == []


def test_rewrite_replaces_a_shard(tmp_path, challenge_samples, fmt):
    suffix = ".zarr" if fmt == "zarr" else ".tar"
    path = tmp_path / "shards" / f"x{suffix}"
    write_shard(fmt, path, [(challenge_samples[0], {})], {})
    rows = write_shard(fmt, path, [(challenge_samples[1], {}), (challenge_samples[2], {})], {})
    assert [s["scenario_id"] for s in iter_shard(path, ["scenario_id"])] == [r["scenario_id"] for r in rows]
    assert [p.name for p in (tmp_path / "shards").iterdir()] == [path.name]
    with pytest.raises(ValueError, match="must be named"):
        write_shard(fmt, tmp_path / "shards" / "x.bad", [], {})


def test_get_decodes_into_rows_of_a_batch(dataset_dir, builders, challenge_samples):
    ds = open_dataset(dataset_dir)
    shape = challenge_samples[0]["input_2d"].shape
    batch = np.zeros((3, *shape), np.float32)
    for row, i in enumerate((4, 0, 2)):
        got = ds.get(i, out={"input_2d": batch[row]})
        assert np.shares_memory(got["input_2d"], batch)
        builders.assert_same_sample(challenge_samples[i], got)
        np.testing.assert_array_equal(batch[row], challenge_samples[i]["input_2d"])


def test_read_and_decode_are_stages_of_one_sample(dataset_dir, builders, challenge_samples, fmt):
    """read(i) gives member bytes grouped as webdataset groups a tar sample; decode of them is ds[i]; the same
    decode stage (format.members.decode_members) takes a tar sample as webdataset itself groups it."""
    from occflow_data.format.members import decode_members
    from occflow_data.storage.shard import iter_shard_members

    ds = open_dataset(dataset_dir, columns=["scenario_id", "input_2d"])
    raw = ds.read(-2)  # sample 3 = shards/t-1, index 1
    assert raw["__url__"] == dataset_dir / "shards" / f"t-1{'.zarr' if fmt == 'zarr' else '.tar'}"
    assert raw["__key__"] == 1
    members = {k: v for k, v in raw.items() if not k.startswith("__")}
    assert list(members) == [f"scenario_id.{'vlen' if fmt == 'zarr' else 'json'}", "input_2d.ofb"]
    _, whole, _ = list(iter_shard_members(raw["__url__"]))[1]
    assert all(bytes(whole[k]) == bytes(v) for k, v in members.items())
    got = ds.decode(raw)
    assert sorted(got) == ["input_2d", "scenario_id"]
    np.testing.assert_array_equal(got["input_2d"], challenge_samples[3]["input_2d"])
    builders.assert_same_sample(ds[3], got)
    with pytest.raises(IndexError):
        ds.read(5)
    bad = {**raw, "input_2d.ofb": raw["input_2d.ofb"][:-3]}
    with pytest.raises(ShardError, match=r"t-1\.(zarr|tar): sample 1: cannot decode member 'input_2d.ofb'"):
        ds.decode(bad)
    as_webdataset_groups_it = {"__key__": "k", "__url__": "x.tar", **members}
    builders.assert_same_sample(got, decode_members(as_webdataset_groups_it, ds.plan))
    with pytest.raises(ShardError, match=r"x\.tar: sample 'k': cannot decode member 'input_2d.ofb'"):
        decode_members({**as_webdataset_groups_it, "input_2d.ofb": b"OFB2"}, ds.plan)
