"""The ray executor on a cluster whose nodes share no disk: a head without CPUs (the driver connects there) and a
second node started with `ray start --address` and its own temp directory, both given the bucket's endpoint and
credentials in their environment. The inputs exist only in the bucket, the dataset goes to the bucket: the
workers read and write objects only, the driver merges from the bucket."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset

pytest.importorskip("ray")
pytestmark = pytest.mark.ray

RAY = str(Path(sys.executable).parent / "ray")


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(argv: list[str], log_path: Path, env: dict, ready: str) -> subprocess.Popen:
    with open(log_path, "w") as log:
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
    end = time.monotonic() + 180
    while ready not in log_path.read_text():
        if proc.poll() is not None or time.monotonic() > end:
            _stop(proc)
            pytest.fail(f"{argv[:3]} did not start:\n{log_path.read_text()[-3000:]}")
        time.sleep(0.5)
    return proc


def _stop(proc: subprocess.Popen) -> None:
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


def test_two_nodes_that_share_no_disk_give_the_dataset_of_a_local_run(s3, tmp_path):
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    inputs = []
    for k in range(2):
        f = tmp_path / f"part-{k}.tfrecord"
        write_scenario_tfrecord(f, generate_scenarios(2, seed=300 + k))
        inputs.append(s3.upload(f, f"womd/{f.name}"))
        f.unlink()  # in the bucket only
    common = {"format": "zarr", "grid": "challenge", "samples_per_shard": 1, "progress": False}
    rasterize_dataset(RasterizeJobConfig(inputs=(s3.url("womd/*.tfrecord"),), out=s3.url("local"), **common))

    head_dir = tempfile.mkdtemp(prefix="rh", dir="/tmp")  # short: Ray's socket paths must stay < 108 bytes
    node_dir = tempfile.mkdtemp(prefix="rn", dir="/tmp")
    token = Path(head_dir) / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {**s3.env, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}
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
        proc = subprocess.run(
            [str(Path(sys.executable).parent / "occflow-data"), "-q", "rasterize", s3.url("womd/*.tfrecord"),
             "--out", s3.url("ray"), "--format", "zarr", "--grid", "challenge", "--samples-per-shard", "1",
             "--executor", "ray", "--address", f"127.0.0.1:{port}", "--workers", "2"],
            capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert any(Path(node_dir).glob("session_*")), "the second node did not use its own temp directory"
    finally:
        for p in reversed(procs):
            _stop(p)
        shutil.rmtree(head_dir, ignore_errors=True)
        shutil.rmtree(node_dir, ignore_errors=True)

    def objects(prefix: str) -> dict[str, bytes]:
        import json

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
