"""hope-train --shards s3://… streams a dataset from a bucket (the loopback S3 server): the losses of the same
steps on the local copy."""

from __future__ import annotations

import json

from click.testing import CliRunner

from hope_model.cli import train_main
from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset


def test_train_two_steps_from_a_bucket_as_from_disk(s3, synth_tfrecord, tmp_path):
    for out in (tmp_path / "ds", s3.url("ds")):
        rasterize_dataset(RasterizeJobConfig(inputs=(str(synth_tfrecord),), out=str(out), progress=False,
                                             format="zarr", grid="challenge", samples_per_shard=2))
    losses = []
    for shards, run in ((s3.url("ds"), tmp_path / "bucket_run"), (str(tmp_path / "ds"), tmp_path / "local_run")):
        res = CliRunner().invoke(train_main, ["--shards", shards, "--variant", "swin", "--preset", "tiny",
                                              "--max-steps", "2", "--batch-size", "2", "--out", str(run),
                                              "--device", "cpu", "--quiet"], catch_exceptions=False)
        assert res.exit_code == 0, res.output
        rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
        losses.append([(r["step"], r["loss"]) for r in rows if "loss" in r])
    assert losses[0] == losses[1] and [s for s, _ in losses[0]][-1] == 2
