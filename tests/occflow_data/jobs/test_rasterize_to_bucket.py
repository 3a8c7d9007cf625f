"""rasterize --out s3://bucket/prefix (the loopback S3 server): every object equals the file a local run writes,
whatever the network does, after a kill -9 anywhere and a rerun; one writer at a time; metadata.json last; no
credential in anything written."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from occflow_data.jobs import JobConfigError, RasterizeJobConfig, rasterize_dataset
from occflow_testing.object_store import DUMMY_KEY_ID, DUMMY_SECRET, DUMMY_TOKEN
from occflow_testing.processes import wait_while_running

OPTS = {"grid": "challenge", "samples_per_shard": 2}


def run(inputs, out: str | Path, **kw):
    return rasterize_dataset(RasterizeJobConfig(inputs=tuple(map(str, inputs)), out=str(out), progress=False,
                                                **{**OPTS, **kw}))


def normalized(rel: str, data: bytes) -> bytes:
    """resolved_config.json without its `out` (the one thing that names where the dataset is), and checksums.json
    without that file's entry; every other file as it is."""
    if rel == "resolved_config.json":
        doc = json.loads(data)
        doc["config"].pop("out")
        return json.dumps(doc, sort_keys=True).encode()
    if rel == "checksums.json":
        return json.dumps([f for f in json.loads(data)["files"] if f[0] != "resolved_config.json"]).encode()
    return data


def local_files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): normalized(p.relative_to(out).as_posix(), p.read_bytes())
            for p in sorted(out.rglob("*")) if p.is_file() and not p.name.startswith(".")}


def bucket_files(s3, prefix: str) -> dict[str, bytes]:
    keys = [k for k in s3.keys() if k.startswith(prefix + "/")]
    return {k[len(prefix) + 1:]: normalized(k[len(prefix) + 1:], s3.get(k)) for k in keys}


def assert_no_credentials(s3) -> None:
    for key in s3.keys():
        data = s3.get(key)
        for secret in (DUMMY_SECRET, DUMMY_TOKEN, DUMMY_KEY_ID):
            assert secret.encode() not in data, (key, secret)


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_every_object_is_the_file_of_a_local_run(s3, synth_inputs, tmp_path, fmt):
    local = run(synth_inputs.files, tmp_path / "ds", format=fmt)
    res = run(synth_inputs.files, s3.url("data/ds"), format=fmt)
    assert res.out_dir == s3.url("data/ds") and (res.num_samples, res.num_shards) == (local.num_samples,
                                                                                       local.num_shards) == (7, 4)
    want, got = local_files(tmp_path / "ds"), bucket_files(s3, "data/ds")
    assert sorted(got) == sorted(want) and "metadata.json" in got and any(k.startswith("shards/") for k in got)
    assert [k for k in want if got[k] != want[k]] == []  # byte for byte, every object
    assert not [k for k in s3.keys() if "/." in k]  # no lock, no probe object left
    assert json.loads(s3.get("data/ds/resolved_config.json"))["config"]["out"] == s3.url("data/ds")
    assert_no_credentials(s3)
    again = run(synth_inputs.files, s3.url("data/ds"), format=fmt)
    assert (again.tasks_run, again.tasks_skipped, again.num_samples) == (0, 3, 7)
    assert bucket_files(s3, "data/ds") == got


def test_metadata_json_is_written_last_and_each_task_commits_with_its_parquet_part(s3, synth_inputs, monkeypatch):
    import occflow_data.urls as urls_pkg
    from occflow_data.jobs import remote

    order: list[str] = []
    real = urls_pkg.write_whole

    def recording(url, data, policy=None):
        order.append(url.split("/ds/", 1)[1])
        return real(url, data, policy)

    monkeypatch.setattr(remote.urls, "write_whole", recording)
    run(synth_inputs.files, s3.url("ds"), format="zarr")
    assert order[-1] == "metadata.json" and order.count("metadata.json") == 1
    for part in [k for k in order if k.endswith(".parquet") and k.startswith("_parts/")]:
        task = part[len("_parts/"):-len(".parquet")]
        mine = [i for i, k in enumerate(order) if k.startswith((f"shards/{task}-", f"_parts/{task}."))]
        assert mine[-1] == order.index(part)  # the task's last write
    groups = [i for i, k in enumerate(order) if k.count("/") == 2 and k.endswith(".zarr/zarr.json")]
    for i in groups:
        shard = order[i].rsplit("/", 1)[0]
        assert max(j for j, k in enumerate(order) if k.startswith(shard + "/")) == i  # a shard's group node last
    assert len(groups) == 4


def test_faults_give_the_dataset_of_a_clean_run(s3, fault_proxy, synth_inputs, monkeypatch):
    run(synth_inputs.files, s3.url("clean"), format="webdataset")
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")  # botocore's own retries off: occflow's retries do the work
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "12")
    monkeypatch.setenv("OCCFLOW_IO_RETRY_DELAY_S", "0")
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.rate = 0.2
    fault_proxy.kinds = ("500", "503", "cut", "short", "reset", "lost")
    res = run(synth_inputs.files, s3.url("faulty"), format="webdataset")
    assert res.num_samples == 7 and res.num_rejects == 0
    assert fault_proxy.injected >= 5, fault_proxy.counts
    assert bucket_files(s3, "faulty") == bucket_files(s3, "clean")


def test_a_live_lock_is_refused_naming_its_holder_and_a_dead_one_is_taken_over(s3, synth_inputs):
    from occflow_data.jobs.remote import ObjectLock

    holder = ObjectLock(s3.url("ds"))
    holder.acquire()
    try:
        with pytest.raises(JobConfigError) as e:
            run(synth_inputs.files, s3.url("ds"))
        assert f"another rasterize run is writing {s3.url('ds')}: host {socket.gethostname()}, pid {os.getpid()}" \
            in str(e.value)
    finally:
        holder.release()
    assert s3.keys() == []  # the refused run wrote nothing
    # A lock whose lease expired (a driver killed on another machine) is taken over.
    stale = {"token": "x", "host": "elsewhere", "pid": 1, "started": "then", "expires_unix": time.time() - 1}
    s3.put("ds/.rasterize.lock", json.dumps(stale).encode())
    assert run(synth_inputs.files, s3.url("ds")).num_samples == 7
    assert ".rasterize.lock" not in " ".join(s3.keys())
    # One that is alive elsewhere is not.
    s3.put("ds/.rasterize.lock", json.dumps({**stale, "expires_unix": time.time() + 600}).encode())
    with pytest.raises(JobConfigError, match="host elsewhere, pid 1"):
        run(synth_inputs.files, s3.url("ds"))


def test_the_lease_is_renewed_and_a_lock_taken_over_stops_its_run(s3):
    from occflow_data.jobs.remote import ObjectLock

    lock = ObjectLock(s3.url("ds"), lease_s=600)
    lock.acquire()
    try:
        first = json.loads(s3.get("ds/.rasterize.lock"))
        assert first["token"] == lock.token and first["pid"] == os.getpid()
        time.sleep(0.01)
        assert lock.renew()
        again = json.loads(s3.get("ds/.rasterize.lock"))
        assert again["token"] == lock.token and again["expires_unix"] > first["expires_unix"]
        lock.check()
        s3.put("ds/.rasterize.lock", json.dumps({**again, "token": "another run"}).encode())  # taken over
        assert not lock.renew()
        with pytest.raises(JobConfigError, match="taken over by another run"):
            lock.check()
    finally:
        lock.release()
    assert json.loads(s3.get("ds/.rasterize.lock"))["token"] == "another run"  # not ours: left alone


def test_a_task_whose_run_no_longer_holds_the_lock_writes_nothing(s3, synth_inputs):
    from occflow_data.jobs.driver import _dataset_meta
    from occflow_data.jobs.inputs import task_name
    from occflow_data.jobs.task import RasterizeTask, run_task

    config = RasterizeJobConfig(inputs=(str(synth_inputs.files[0]),), out=s3.url("ds"), **OPTS)
    task = RasterizeTask(name=task_name(synth_inputs.files[0]), input_path=str(synth_inputs.files[0]),
                         out_dir=s3.url("ds"), format="zarr", grid="challenge", raster=config.raster,
                         samples_per_shard=2, strict=False, dataset_meta=_dataset_meta(config), lock_token="gone")
    with pytest.raises(JobConfigError, match="no longer holds this task's run"):
        run_task(task)
    assert s3.keys() == []


def test_a_store_without_conditional_create_is_refused(gcs, synth_inputs):
    """gs:// goes the same way; the GCS emulator ignores ifGenerationMatch (GCS honours it), so no lock could keep
    two writers apart there: refused before anything is written."""
    with pytest.raises(JobConfigError, match="does not refuse a second create"):
        run(synth_inputs.files, gcs.url("ds"))
    assert gcs.keys() == []


# --- kill -9 and concurrent writers: the CLI as users run it ----------------------------------------------------

def cli(*args: str) -> list[str]:
    return [str(Path(sys.executable).parent / "occflow-data"), "-q", "rasterize", *args]


def rasterize_argv(files, out: str) -> list[str]:
    return cli(*map(str, files), "--out", out, "--format", "zarr", "--grid", "challenge", "--workers", "1",
               "--samples-per-shard", "1")


@pytest.fixture(scope="module")
def three_files(tmp_path_factory) -> list[Path]:
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("bucket_kill_inputs")
    files = []
    for i in range(3):
        f = d / f"part-{i}.tfrecord"
        write_scenario_tfrecord(f, generate_scenarios(2, seed=200 + i))
        files.append(f)
    return files


def through(s3, proxy) -> dict[str, str]:
    """The environment of a child whose requests go through the proxy (which can stop it at a chosen request)."""
    return {**s3.env, "AWS_ENDPOINT_URL": proxy.endpoint, "AWS_MAX_ATTEMPTS": "1"}


def test_kill_9_at_any_point_then_the_same_command_gives_the_uninterrupted_dataset(s3, fault_proxy, three_files,
                                                                                    tmp_path):
    run(three_files, s3.url("ref"), format="zarr", samples_per_shard=1)
    want = bucket_files(s3, "ref")
    argv = rasterize_argv(three_files, s3.url("ds"))
    # Each child is stopped at one upload (never relayed), killed there, then the next one starts.
    moments = [("PUT", "/ds/_parts/"),  # a worker after its task's shards, before its part files
               ("PUT", ".zarr/input_2d"),  # a worker mid-shard (a task done before it: the lock's leftovers too)
               ("PUT", "/ds/manifest.parquet")]  # the driver mid-merge: every task done, no metadata.json
    for method, where in moments:
        fault_proxy._released.clear()
        reached = fault_proxy.hold_next(method, where, relay=False)
        proc = subprocess.Popen(argv, env=through(s3, fault_proxy), cwd=tmp_path, stderr=subprocess.DEVNULL)
        try:
            assert wait_while_running(reached.is_set, proc), f"the job ended before {where}"
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=60)
            fault_proxy.release()
        assert "ds/metadata.json" not in s3.keys()
        assert "ds/.rasterize.lock" in s3.keys()  # the killed driver's: taken over (its pid is dead here)
        if where == "/ds/_parts/":  # the killed task's shards are there, its part files not
            assert any(k.startswith("ds/shards/") for k in s3.keys())
    proc = subprocess.run(argv, env=s3.env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert bucket_files(s3, "ds") == want
    assert "ds/.rasterize.lock" not in s3.keys()

    # A worker killed mid-shard after an earlier run, made exactly: a zarr shard's objects without its group
    # node and no parquet part for its task; and the merged files gone, as a kill mid-merge leaves them.
    keys = [k for k in s3.keys() if k.startswith("ds/")]
    shard = next(k for k in keys if k.endswith(".zarr/zarr.json") and k.count("/") == 3)
    task = shard.split("/")[2].rsplit("-", 1)[0]
    s3._client.delete_object(Bucket=s3.name, Key=shard)
    s3._client.delete_object(Bucket=s3.name, Key=f"ds/_parts/{task}.parquet")
    for final in ("metadata.json", "manifest.parquet", "checksums.json"):
        s3._client.delete_object(Bucket=s3.name, Key=f"ds/{final}")
    res = run(three_files, s3.url("ds"), format="zarr", samples_per_shard=1)
    assert (res.tasks_run, res.tasks_skipped) == (1, 2)
    assert bucket_files(s3, "ds") == want


def test_two_concurrent_writers_one_runs_the_other_is_refused_naming_it(s3, fault_proxy, three_files, tmp_path):
    argv = rasterize_argv(three_files[:2], s3.url("ds"))
    reached = fault_proxy.hold_next("PUT", "/ds/_parts/")  # the first, holding the lock, stopped at a commit
    first = subprocess.Popen(argv, env=through(s3, fault_proxy), cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_while_running(reached.is_set, first)
        second = subprocess.run(argv, env=s3.env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    finally:
        fault_proxy.release()
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err[-2000:]
    assert second.returncode == 1
    assert f"another rasterize run is writing {s3.url('ds')}: host {socket.gethostname()}, pid {first.pid}" \
        in second.stderr
    assert "ds/metadata.json" in s3.keys() and "ds/.rasterize.lock" not in s3.keys()
    assert_no_credentials(s3)
