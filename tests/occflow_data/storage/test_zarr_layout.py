"""The zarr group layout: input_2d as one chunk file per sample, the other arrays sharded; older groups that hold
input_2d sharded still read, validate and open with plain zarr."""

from __future__ import annotations

import json

import numpy as np
import pytest
import zarr

from occflow_data.dataset import open_dataset, validate_dataset
from occflow_data.storage import zarr_shard


def _group(root):
    return root / "shards" / "t-0.zarr"


def test_input_2d_is_one_chunk_file_per_sample_and_the_rest_one_shard_file(tmp_path, builders, challenge_samples):
    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples, per_shard=2)
    g = _group(root)
    doc = json.loads((g / "input_2d" / "zarr.json").read_text())
    assert [c["name"] for c in doc["codecs"]] == ["occflow"]
    assert doc["chunk_grid"]["configuration"]["chunk_shape"] == [1, *doc["shape"][1:]]
    assert sorted(p.relative_to(g).as_posix() for p in (g / "input_2d" / "c").rglob("*") if p.is_file()) == [
        "input_2d/c/0/0/0/0", "input_2d/c/1/0/0/0"]
    flow = json.loads((g / "gt_vehicles_flow" / "zarr.json").read_text())
    assert flow["codecs"][0]["name"] == "sharding_indexed"
    manifest_files = open_dataset(root).manifest.column("member_files").to_pylist()
    assert [f for f in manifest_files[1] if "/input_2d/" in f] == ["shards/t-0.zarr/input_2d/c/1/0/0/0"]
    x = zarr.open_group(str(g), mode="r")["input_2d"]
    assert x[1].tobytes() == challenge_samples[1]["input_2d"].tobytes()
    assert x[0:2].tobytes() == np.stack([s["input_2d"] for s in challenge_samples[:2]]).tobytes()
    assert validate_dataset(root).ok


def test_a_group_written_with_input_2d_sharded_still_reads_and_validates(tmp_path, builders, challenge_samples,
                                                                         monkeypatch):
    with monkeypatch.context() as m:  # the layout before per-sample input_2d chunks
        m.setattr(zarr_shard, "PER_SAMPLE_KEYS", ())
        root = builders.write_dataset(tmp_path / "old", "zarr", challenge_samples, per_shard=2)
    g = _group(root)
    assert json.loads((g / "input_2d" / "zarr.json").read_text())["codecs"][0]["name"] == "sharding_indexed"
    assert (g / "input_2d" / "c" / "0" / "0" / "0" / "0").is_file()
    ds = open_dataset(root)
    for i, s in enumerate(challenge_samples[:2]):
        assert ds[i]["input_2d"].tobytes() == s["input_2d"].tobytes()
    assert zarr.open_group(str(g), mode="r")["input_2d"][1].tobytes() == challenge_samples[1]["input_2d"].tobytes()
    report = validate_dataset(root)
    assert report.ok, report.faults
    assert [i for i, *_ in zarr_shard.iter_zarr_members(g)] == [0, 1]


def test_a_missing_per_sample_chunk_file_is_a_fault_naming_it(tmp_path, builders, challenge_samples):
    root = builders.write_dataset(tmp_path / "ds", "zarr", challenge_samples, per_shard=2)
    (_group(root) / "input_2d" / "c" / "1" / "0" / "0" / "0").unlink()
    report = validate_dataset(root)
    assert not report.ok
    assert any("input_2d/c/1/0/0/0" in str(f) for f in report.faults), report.faults
    with pytest.raises(Exception, match="input_2d"):
        open_dataset(root)[1]
