"""torchrun with 2 CPU processes (gloo, loopback): ranks read disjoint data, step together, end with equal weights."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import torch

from hope_model.checkpoint import load_checkpoint


def test_torchrun_two_cpu_ranks(tmp_path):
    from occflow_testing import train_data as h

    shards = h.write_dataset(tmp_path / "train", h.rasterized_samples(5, seed=41), "webdataset", per_shard=2)
    val = h.write_dataset(tmp_path / "val", h.rasterized_samples(2, seed=42), "zarr", per_shard=2)
    run = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "hope_model.cli", "train", "--shards", str(shards), "--val-shards", str(val),
           "--max-steps", "2", "--batch-size", "1", "--out", str(run), "--device", "cpu", "--log-every", "1",
           "--ckpt-every", "1", "--record-samples", "--quiet"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    per_rank = [[json.loads(x) for x in (run / f"samples-rank{r}.jsonl").read_text().splitlines()] for r in (0, 1)]
    ids = [[sid for rec in recs for sid in rec["scenario_id"]] for recs in per_rank]
    assert [len(x) for x in ids] == [2, 2]  # 5 scenes over 2 ranks: 2 each, 1 dropped so no rank waits
    assert not set(ids[0]) & set(ids[1])
    assert [r["step"] for r in per_rank[0]] == [r["step"] for r in per_rank[1]] == [0, 1]

    events = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    done = events[-1]
    assert done["event"] == "done" and len(done["weights_sha256"]) == 2
    assert done["weights_sha256"][0] == done["weights_sha256"][1]  # DDP kept the replicas identical
    ev = [e for e in events if e.get("event") == "eval"]
    assert ev and ev[-1]["num_scenarios"] == 2  # validation split over ranks, sums all-reduced
    ck = load_checkpoint(run / "last.pt")
    assert ck["data"]["world_size"] == 2 and ck["step"] == 2 and len(ck["rng"]) == 2
    assert not torch.equal(ck["rng"][0]["torch"], ck["rng"][1]["torch"])  # per-rank latent sample streams
