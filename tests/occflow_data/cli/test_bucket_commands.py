"""validate, inspect and evaluate given URLs of a dataset (and of submission files) in a bucket (the loopback S3
server): the answers of the local copy, messages naming the URL."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset
from occflow_data.dataset import open_dataset, read_manifest


@pytest.fixture
def bucket_dataset(s3, synth_tfrecord, tmp_path):
    """The synthetic file rasterized to a local directory and to s3://<bucket>/ds (webdataset, challenge)."""
    for out in (tmp_path / "ds", s3.url("ds")):
        rasterize_dataset(RasterizeJobConfig(inputs=(str(synth_tfrecord),), out=str(out), progress=False,
                                             format="webdataset", grid="challenge", samples_per_shard=2))
    return tmp_path / "ds", s3.url("ds")


def test_validate_a_url(s3, bucket_dataset):
    local, url = bucket_dataset
    res = CliRunner().invoke(cli, ["validate", url])
    assert res.exit_code == 0, res.output
    assert "4 samples in 2 shards, 4 checked, 0 faults" in res.output and "occflow-fetch" not in res.output
    row = read_manifest(local).to_pylist()[1]
    key = f"ds/{row['member_files'][3]}"
    raw = bytearray(s3.get(key))
    raw[row["member_offsets"][3] + 5] ^= 0x80
    s3.put(key, bytes(raw))
    res = CliRunner().invoke(cli, ["validate", "--json", url])
    assert res.exit_code == 1
    faults = json.loads(res.output)["faults"]
    assert any(f["shard"] == row["shard"] and f["sample"] == 1 for f in faults), faults
    res = CliRunner().invoke(cli, ["validate", s3.url("nothing")])
    assert res.exit_code == 1 and s3.url("nothing/metadata.json") in res.output


def test_inspect_a_url(bucket_dataset):
    local, url = bucket_dataset
    got = CliRunner().invoke(cli, ["inspect", url])
    want = CliRunner().invoke(cli, ["inspect", str(local)])
    assert got.exit_code == want.exit_code == 0, got.output
    assert got.output.replace(url, "DS") == want.output.replace(str(local), "DS")


def test_evaluate_urls_of_shards_and_predictions(s3, bucket_dataset, tmp_path):
    from occflow_data.metrics.evaluate import GT_COLUMNS
    from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, write_submission_files

    local, url = bucket_dataset
    rng = np.random.default_rng(0)
    preds = []
    for s in open_dataset(local, columns=list(GT_COLUMNS)):
        obs = np.clip(s["gt_vehicles_observed_occupancy"] * 0.8 + rng.random((8, 256, 256)) * 0.2, 0, 1)
        occ = np.clip(s["gt_vehicles_occluded_occupancy"] * 0.5, 0, 1)
        preds.append(ScenarioPredictionArrays(s["scenario_id"], obs, occ,
                                              s["gt_vehicles_flow"] + rng.uniform(-2, 2, (8, 256, 256, 2))))
    info = SubmissionInfo("me@example.com", "occflow-test", ("A. Author",), "occflow", "test", "https://example.com",
                          False, False, False, "1M")
    paths = write_submission_files(tmp_path / "sub", preds, info, num_shards=2)
    for p in paths:
        s3.upload(p, f"subs/run1/{p.name}")
    want = CliRunner().invoke(cli, ["evaluate", "--shards", str(local), "--predictions", str(tmp_path / "sub"),
                                    "--json", "--workers", "1"])
    got = CliRunner().invoke(cli, ["evaluate", "--shards", url, "--predictions", s3.url("subs/run1"), "--json",
                                   "--workers", "1"])
    assert want.exit_code == got.exit_code == 0, got.output
    assert json.loads(got.output) == json.loads(want.output)
