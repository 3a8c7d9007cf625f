"""kill -9 of a running `occflow-data rasterize`, then a rerun: the dataset equals an uninterrupted run's, byte
for byte."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from occflow_testing.processes import wait_while_running

CLI = [sys.executable, "-c", "from occflow_data.cli.main import cli; cli()"]


def rasterize_argv(files, out: Path) -> list[str]:
    return [*CLI, "-q", "rasterize", *map(str, files), "--out", str(out), "--format", "webdataset",
            "--grid", "challenge", "--workers", "1", "--samples-per-shard", "2"]


def kill9(proc: subprocess.Popen) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.fixture(scope="module")
def four_files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("kill_inputs")
    files = []
    for i in range(4):
        f = d / f"part-{i}.tfrecord"
        write_scenario_tfrecord(f, generate_scenarios(3, seed=100 + i))
        files.append(f)
    return files


def test_kill_9_at_two_moments_then_rerun(four_files, tmp_path: Path, dataset_digest):
    ref = tmp_path / "ref"
    subprocess.run(rasterize_argv(four_files, ref), check=True, timeout=600)
    want = dataset_digest(ref)

    out = tmp_path / "ds"
    log = open(tmp_path / "run.log", "w")
    # 1) kill right after the first task's part file appears (between tasks / early in the second)
    proc = subprocess.Popen(rasterize_argv(four_files, out), stdout=log, stderr=subprocess.STDOUT)
    parts = out / "_parts"
    assert wait_while_running(lambda: parts.is_dir() and any(p.suffix == ".parquet" for p in parts.iterdir()), proc), \
        "the run ended before it could be killed"
    kill9(proc)
    assert not (out / "manifest.parquet").exists()
    done_after_first_kill = sorted(p.name for p in parts.iterdir() if p.suffix == ".parquet")
    assert 1 <= len(done_after_first_kill) < 4

    # 2) rerun, and kill it again as soon as it creates anything new in shards/ (mid-shard, a temp file)
    shards = out / "shards"
    seen = {p.name for p in shards.iterdir()}
    proc = subprocess.Popen(rasterize_argv(four_files, out), stdout=log, stderr=subprocess.STDOUT)
    if wait_while_running(lambda: any(p.name not in seen for p in shards.iterdir()), proc):
        kill9(proc)
    assert proc.returncode != 0, "the rerun finished before it could be killed"

    # 3) rerun to the end: same dataset as the uninterrupted run, nothing left over
    subprocess.run(rasterize_argv(four_files, out), check=True, timeout=600, stdout=log, stderr=subprocess.STDOUT)
    assert dataset_digest(out) == want
    assert sorted(p.name for p in shards.iterdir()) == sorted(p.name for p in (ref / "shards").iterdir())
    assert sorted(p.name for p in parts.iterdir()) == sorted(p.name for p in (ref / "_parts").iterdir())
