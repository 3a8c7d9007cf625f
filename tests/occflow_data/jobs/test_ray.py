"""The ray executor against a real local Ray cluster on loopback, started and stopped by this module: a head
without CPUs (the drivers connect there) and a second node started with `ray start --address` and its own temp
directory, both given the loopback S3 server's endpoint and dummy credentials in their environment (Ray workers
inherit the environment of their node's `ray start`, not the driver's). One cluster serves every test here: the
local-files run, the bucket-only run of nodes that share no disk, and the SIGTERM of a job on it."""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset
from occflow_testing.object_store import _UNSET, offline_env

pytest.importorskip("ray")

pytestmark = pytest.mark.ray
CLI = [sys.executable, "-c", "from occflow_data.cli.main import cli; cli()"]
RAY = str(Path(sys.executable).parent / "ray")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(argv: list[str], log_path: Path, env: dict, ready: str, tries: int = 2) -> subprocess.Popen:
    """`argv` (a `ray start --block`) in its own process group, once its log says `ready`. A second try when the
    first exits: on a loaded machine `ray start` gives up when its raylet takes over 30 s to register (Ray's fixed
    limit), which says nothing of occflow."""
    for attempt in range(1, tries + 1):
        with open(log_path, "w") as log:
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
        end = time.monotonic() + 180
        while ready not in log_path.read_text():
            if proc.poll() is not None or time.monotonic() > end:
                _stop(proc)
                if attempt == tries or "timed out during startup" not in log_path.read_text():
                    pytest.fail(f"{argv[:3]} did not start:\n{log_path.read_text()[-3000:]}")
                break
            time.sleep(0.5)
        else:
            return proc
    raise AssertionError("unreachable")


def _stop(proc: subprocess.Popen) -> None:
    """`ray start --block` stops the processes it started on SIGTERM; the group kill catches stragglers."""
    try:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _node_ports() -> list[str]:
    return [f"--node-manager-port={free_port()}", f"--object-manager-port={free_port()}",
            f"--metrics-export-port={free_port()}", f"--dashboard-agent-listen-port={free_port()}",
            f"--dashboard-agent-grpc-port={free_port()}", f"--runtime-env-agent-port={free_port()}"]


@dataclasses.dataclass(frozen=True)
class Cluster:
    """A running two-node cluster: the head's HOST:PORT, the drivers' environment, the second node's temp dir."""

    address: str
    env: dict[str, str]
    node_dir: Path


@pytest.fixture(scope="module")
def ray_cluster(s3_server) -> Cluster:
    """A head with 0 CPUs and a node with 2 CPUs and its own temp directory, token auth with a fresh token (so
    ~/.ray plays no part) and the S3 server in their environment; stopped after the module."""
    head_dir = tempfile.mkdtemp(prefix="rh", dir="/tmp")  # short: Ray's socket paths must stay < 108 bytes
    node_dir = tempfile.mkdtemp(prefix="rn", dir="/tmp")
    token = Path(head_dir) / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {k: v for k, v in os.environ.items() if k not in _UNSET}
    env.update(offline_env(s3_server.endpoint), RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token))
    port = free_port()
    procs = []
    try:
        procs.append(_start([RAY, "start", "--head", "--block", "--node-ip-address=127.0.0.1", f"--port={port}",
                             "--num-cpus=0", "--include-dashboard=false", "--disable-usage-stats",
                             f"--temp-dir={head_dir}", f"--ray-client-server-port={free_port()}",
                             f"--dashboard-port={free_port()}", *_node_ports()],
                            Path(head_dir) / "head.log", {**env, "TMPDIR": head_dir}, "Ray runtime started"))
        procs.append(_start([RAY, "start", f"--address=127.0.0.1:{port}", "--block", "--node-ip-address=127.0.0.1",
                             "--num-cpus=2", "--disable-usage-stats", f"--temp-dir={node_dir}", *_node_ports()],
                            Path(node_dir) / "node.log", {**env, "TMPDIR": node_dir}, "Ray runtime started"))
        yield Cluster(f"127.0.0.1:{port}", env, Path(node_dir))
    finally:
        for p in reversed(procs):
            _stop(p)
        shutil.rmtree(head_dir, ignore_errors=True)
        shutil.rmtree(node_dir, ignore_errors=True)


def test_ray_executor_gives_the_local_dataset(ray_cluster: Cluster, synth_inputs, tmp_path: Path, dataset_digest):
    files = [str(f) for f in synth_inputs.files[1:]]  # 2 small files
    common = ["--format", "zarr", "--grid", "challenge", "--samples-per-shard", "1"]
    subprocess.run(
        [*CLI, "-q", "rasterize", *files, "--out", str(tmp_path / "local"), *common], check=True, timeout=300
    )
    proc = subprocess.run(
        [*CLI, "-v", "rasterize", *files, "--out", str(tmp_path / "ray"), *common, "--executor", "ray",
         "--address", ray_cluster.address, "--workers", "2", "--quiet"],
        capture_output=True, text=True, timeout=300, env=ray_cluster.env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"connecting to Ray at {ray_cluster.address}" in proc.stderr
    assert dataset_digest(tmp_path / "ray") == dataset_digest(tmp_path / "local")
    from occflow_data.dataset import validate_dataset

    assert validate_dataset(tmp_path / "ray").ok


def test_two_nodes_that_share_no_disk_give_the_dataset_of_a_local_run(ray_cluster: Cluster, s3, tmp_path):
    """The inputs exist only in the bucket, the dataset goes to the bucket: the workers (all on the second node,
    the head has no CPUs) read and write objects only, the driver merges from the bucket."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    inputs = []
    for k in range(2):
        f = tmp_path / f"part-{k}.tfrecord"
        write_scenario_tfrecord(f, generate_scenarios(2, seed=300 + k))
        inputs.append(s3.upload(f, f"womd/{f.name}"))
        f.unlink()  # in the bucket only
    common = {"format": "zarr", "grid": "challenge", "samples_per_shard": 1, "progress": False}
    rasterize_dataset(RasterizeJobConfig(inputs=(s3.url("womd/*.tfrecord"),), out=s3.url("local"), **common))

    proc = subprocess.run(
        [str(Path(sys.executable).parent / "occflow-data"), "-q", "rasterize", s3.url("womd/*.tfrecord"),
         "--out", s3.url("ray"), "--format", "zarr", "--grid", "challenge", "--samples-per-shard", "1",
         "--executor", "ray", "--address", ray_cluster.address, "--workers", "2"],
        capture_output=True, text=True, timeout=300, env={**ray_cluster.env, **s3.env}, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert any(ray_cluster.node_dir.glob("session_*")), "the second node did not use its own temp directory"

    def objects(prefix: str) -> dict[str, bytes]:
        out = {}
        for k in s3.keys():
            if k.startswith(prefix + "/"):
                rel, data = k[len(prefix) + 1:], s3.get(k)
                if rel == "resolved_config.json":
                    doc = json.loads(data)
                    doc["config"] = {**doc["config"], "out": None, "executor": None, "address": None,
                                     "workers": None}
                    data = json.dumps(doc, sort_keys=True).encode()
                elif rel == "checksums.json":
                    data = json.dumps([f for f in json.loads(data)["files"] if f[0] != "resolved_config.json"])
                out[rel] = data
        return out

    want, got = objects("local"), objects("ray")
    assert sorted(got) == sorted(want) and "metadata.json" in got
    assert [k for k in want if got[k] != want[k]] == []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=lambda s: signal.Signals(s).name)
def test_a_stopped_ray_job_leaves_no_process_and_no_late_write(ray_cluster: Cluster, tmp_path: Path, sig):
    """SIGTERM, on the cluster (--address, the module's cluster): the job's tasks are cancelled (their cleanup
    runs), exit 143, no temporary and no lock left. SIGKILL, of a job that started its own local Ray instance: the
    instance is the job's, and its reaper ends every process of it. Either way nothing is written afterwards."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord
    from occflow_testing.processes import command, kill_group, start, survivors, tree, wait_for

    inputs = []
    for k in range(3):
        inputs.append(tmp_path / f"in-{k}.tfrecord")
        write_scenario_tfrecord(inputs[-1], generate_scenarios(6, seed=70 + k))
    out = tmp_path / "ds"
    where = ["--address", ray_cluster.address] if sig == signal.SIGTERM else []
    proc = start(command("occflow-data") + ["-q", "rasterize", *map(str, inputs), "--out", str(out), "--executor",
                                            "ray", *where, "--workers", "2", "--samples-per-shard", "1"],
                 env=ray_cluster.env)
    try:
        assert wait_for(lambda: any((out / "shards").glob("*.zarr")) or proc.poll() is not None, 300), "no shard"
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == (-sig if sig == signal.SIGKILL else 143), err
        left = survivors(proc.pid, timeout=20)
        assert not left, left
        before = tree(out)
        time.sleep(1.0)
        assert tree(out) == before
    finally:
        kill_group(proc.pid)
    if sig == signal.SIGTERM:
        assert err.strip().splitlines()[-1] == "Error: stopped by SIGTERM"
        assert [p for p in before if Path(p).name.startswith(".")] == []  # no temporaries, no lock
