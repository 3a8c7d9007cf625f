"""The ray executor against a real local Ray head on loopback, started and stopped by this module."""

from __future__ import annotations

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

pytest.importorskip("ray")

pytestmark = pytest.mark.ray
CLI = [sys.executable, "-c", "from occflow_data.cli.main import cli; cli()"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_env():
    """Environment of the head and its drivers: token auth with a fresh token, so ~/.ray plays no part."""
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's unix socket paths must stay < 108 bytes
    token = Path(temp) / "auth_token"
    token.write_text(secrets.token_hex(32))
    yield temp, {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}
    shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def ray_head(ray_env):
    """HOST:PORT of a Ray head (2 CPUs) run by `ray start --block` in its own process group; stopped afterwards."""
    temp, env = ray_env
    port = free_port()
    argv = [
        str(Path(sys.executable).parent / "ray"),
        "start",
        "--head",
        "--block",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp}",
        f"--ray-client-server-port={free_port()}",
        f"--dashboard-port={free_port()}",
        f"--dashboard-agent-listen-port={free_port()}",
        f"--dashboard-agent-grpc-port={free_port()}",
        f"--metrics-export-port={free_port()}",
        f"--runtime-env-agent-port={free_port()}",
    ]
    log_path = Path(temp) / "head.log"
    with open(log_path, "w") as log:
        head = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
    try:
        end = time.monotonic() + 180
        while "Ray runtime started" not in log_path.read_text():
            if head.poll() is not None or time.monotonic() > end:
                pytest.fail(f"ray head did not start:\n{log_path.read_text()[-3000:]}")
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        # `ray start --block` stops the processes it started on SIGTERM; the group kill catches stragglers.
        try:
            head.send_signal(signal.SIGTERM)
            head.wait(timeout=60)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
        try:
            os.killpg(head.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_ray_executor_gives_the_local_dataset(ray_head: str, ray_env, synth_inputs, tmp_path: Path, dataset_digest):
    files = [str(f) for f in synth_inputs.files[1:]]  # 2 small files
    common = ["--format", "zarr", "--grid", "challenge", "--samples-per-shard", "1"]
    subprocess.run(
        [*CLI, "-q", "rasterize", *files, "--out", str(tmp_path / "local"), *common], check=True, timeout=300
    )
    proc = subprocess.run(
        [*CLI, "-v", "rasterize", *files, "--out", str(tmp_path / "ray"), *common, "--executor", "ray",
         "--address", ray_head, "--workers", "2", "--quiet"],
        capture_output=True, text=True, timeout=300, env=ray_env[1],
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"connecting to Ray at {ray_head}" in proc.stderr
    assert dataset_digest(tmp_path / "ray") == dataset_digest(tmp_path / "local")
    from occflow_data.dataset import validate_dataset

    assert validate_dataset(tmp_path / "ray").ok


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=lambda s: signal.Signals(s).name)
def test_a_stopped_ray_job_leaves_no_process_and_no_late_write(ray_head: str, ray_env, tmp_path: Path, sig):
    """SIGTERM, on the cluster (--address, the module's head): the job's tasks are cancelled (their cleanup runs),
    exit 143, no temporary and no lock left. SIGKILL, of a job that started its own local Ray instance: the
    instance is the job's, and its reaper ends every process of it. Either way nothing is written afterwards."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord
    from occflow_testing.processes import command, kill_group, start, survivors, tree, wait_for

    _, env = ray_env
    inputs = []
    for k in range(3):
        inputs.append(tmp_path / f"in-{k}.tfrecord")
        write_scenario_tfrecord(inputs[-1], generate_scenarios(6, seed=70 + k))
    out = tmp_path / "ds"
    where = ["--address", ray_head] if sig == signal.SIGTERM else []
    proc = start(command("occflow-data") + ["-q", "rasterize", *map(str, inputs), "--out", str(out), "--executor",
                                            "ray", *where, "--workers", "2", "--samples-per-shard", "1"], env=env)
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
