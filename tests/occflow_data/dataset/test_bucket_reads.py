"""A dataset in a bucket (the loopback S3 server), read back: open_dataset over its URL gives the samples of the
local copy, a channel subset reads only its groups, an unfinished dataset says so; plain zarr and plain webdataset
read the bucket's shards in a fresh interpreter, as users do."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from occflow_data.errors import ShardError
from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset
from occflow_data.dataset import open_dataset


def rasterize(inputs, out, fmt: str):
    return rasterize_dataset(RasterizeJobConfig(inputs=tuple(map(str, inputs)), out=str(out), progress=False,
                                                format=fmt, grid="challenge", samples_per_shard=2))


@pytest.fixture(scope="module")
def synth_inputs(tmp_path_factory):
    """Two synthetic WOMD files of 4 and 3 scenes."""
    from types import SimpleNamespace

    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("bucket_reads")
    files = [d / "a.tfrecord", d / "b.tfrecord"]
    write_scenario_tfrecord(files[0], generate_scenarios(4, seed=31))
    write_scenario_tfrecord(files[1], generate_scenarios(3, seed=32))
    return SimpleNamespace(files=files)


@pytest.fixture(params=["zarr", "webdataset"])
def both(request, s3, synth_inputs, tmp_path):
    """(local dataset dir, its URL in the bucket, format): the same job written to both."""
    fmt = request.param
    rasterize(synth_inputs.files, tmp_path / "ds", fmt)
    rasterize(synth_inputs.files, s3.url("ds"), fmt)
    return tmp_path / "ds", s3.url("ds"), fmt


def assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k
        else:
            assert a[k] == b[k], k


def test_open_dataset_over_the_url_gives_the_local_samples(both):
    local, url, _ = both
    a, b = open_dataset(local), open_dataset(url)
    assert len(a) == len(b) == 7 and b.metadata == a.metadata and b.root == url
    for i in range(len(a)):
        assert_same(a[i], b[i])
    sub_a = open_dataset(local, columns=["input_2d", "scenario_id"], channels="vehicle_occupancy")
    sub_b = open_dataset(url, columns=["input_2d", "scenario_id"], channels="vehicle_occupancy")
    assert_same(sub_a[3], sub_b[3])
    assert sub_b[3]["input_2d"].shape[0] == 11


def test_a_column_subset_reads_only_its_members(s3, synth_inputs, monkeypatch):
    from occflow_data import urls

    rasterize(synth_inputs.files, s3.url("ds"), "zarr")
    asked: list[int] = []
    real = urls.read_range

    def counting(url, offset, size, policy=None):
        asked.append(size)
        return real(url, offset, size, policy)

    monkeypatch.setattr(urls, "read_range", counting)
    ds = open_dataset(s3.url("ds"))
    ds[0]
    whole = sum(asked)
    asked.clear()
    sub = open_dataset(s3.url("ds"), columns=["input_2d"], channels="vehicle_occupancy")
    sub[0]
    row = sub.manifest.slice(0, 1).to_pylist()[0]
    need = [size for name, size in zip(row["member_names"], row["member_sizes"]) if name.startswith("input_2d.")]
    assert asked == need and sum(need) < whole  # one ranged GET per member needed, nothing else
    assert whole == sum(row["member_sizes"])


def test_an_unfinished_dataset_says_so(s3, synth_inputs):
    rasterize(synth_inputs.files, s3.url("ds"), "webdataset")
    s3._client.delete_object(Bucket=s3.name, Key="ds/metadata.json")
    with pytest.raises(ShardError, match="incomplete dataset .* run it again"):
        open_dataset(s3.url("ds"))
    with pytest.raises(ShardError, match="dataset has no metadata.json"):
        open_dataset(s3.url("nothing-here"))


def _fresh(code: str, env: dict) -> dict:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_plain_zarr_reads_a_shard_in_the_bucket(s3, synth_inputs, tmp_path):
    rasterize(synth_inputs.files, tmp_path / "ds", "zarr")
    rasterize(synth_inputs.files, s3.url("ds"), "zarr")
    shard = sorted(p.name for p in (tmp_path / "ds" / "shards").glob("*.zarr"))[0]
    np.save(tmp_path / "occ.npy", open_dataset(tmp_path / "ds")[0]["input_2d"][0:22])
    got = _fresh(f"""
        import json, numpy as np, zarr
        g = zarr.open_group({s3.url("ds/shards/" + shard)!r}, mode="r",
                            storage_options={{"endpoint_url": {s3.endpoint!r}}})
        occ = g["input_2d"][0, 0:22]  # ranged reads of the occupancy group's chunks
        root = zarr.open_group({s3.url("ds")!r}, mode="r", storage_options={{"endpoint_url": {s3.endpoint!r}}})
        print(json.dumps({{"same": occ.tobytes() == np.load({str(tmp_path / "occ.npy")!r}).tobytes(),
                          "ids": list(g["scenario_id"][:]), "shards": sorted(root["shards"].group_keys())}}))
    """, s3.env)
    assert got["same"]
    assert got["shards"] == sorted(p.name for p in (tmp_path / "ds" / "shards").glob("*.zarr"))
    assert got["ids"] == [r["scenario_id"] for r in open_dataset(tmp_path / "ds").manifest.to_pylist()
                          if r["shard"] == f"shards/{shard}"]


def test_plain_webdataset_streams_the_bucket_shards(s3, synth_inputs, tmp_path):
    rasterize(synth_inputs.files, s3.url("ds"), "webdataset")
    tars = [s3.url(k) for k in s3.keys() if k.endswith(".tar")]
    want = [r["scenario_id"] for r in open_dataset(s3.url("ds")).manifest.to_pylist()]
    got = _fresh(f"""
        import json, fsspec, webdataset as wds
        from webdataset.gopen import gopen_schemes
        from occflow_data.storage import occflow_decoder
        # webdataset opens URLs through gopen: give it s3:// by fsspec (or use "pipe:aws s3 cp URL -")
        gopen_schemes["s3"] = lambda url, mode="rb", bufsize=8192: fsspec.open(url, mode).open()
        out = [s["scenario_id.json"] for s in wds.WebDataset({tars!r}, shardshuffle=False).decode(
            occflow_decoder, pre=[], post=[])]
        print(json.dumps(out))
    """, s3.env)
    assert got == want
