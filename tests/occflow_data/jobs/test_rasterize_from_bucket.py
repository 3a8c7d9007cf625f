"""rasterize from an object store (the loopback S3 server): the dataset of the same files on local disk, whatever
the network does; remote errors are one line; a changed object is rasterized anew; no credential is written."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from occflow_data.jobs import JobConfigError, RasterizeJobConfig, rasterize_dataset
from occflow_data.jobs.inputs import task_name
from occflow_data.dataset import open_dataset, read_manifest, validate_dataset
from occflow_testing.object_store import DUMMY_KEY_ID, DUMMY_SECRET, DUMMY_TOKEN

ROOT = Path(__file__).resolve().parents[3]


def run(inputs, out: Path, **kw):
    return rasterize_dataset(RasterizeJobConfig(inputs=tuple(str(p) for p in inputs), out=str(out), progress=False,
                                                **kw))


def files_of(out: Path) -> dict[str, bytes]:
    """Every file of a dataset directory by relative path (resolved_config.json without its `out`)."""
    got = {}
    for p in sorted(out.rglob("*")):
        if p.is_file() and p.name != ".lock":
            data = p.read_bytes()
            if p.name == "resolved_config.json":  # `out` differs, and so its entry in checksums.json
                doc = json.loads(data)
                doc["config"].pop("out")
                data = json.dumps(doc, sort_keys=True).encode()
            elif p.name == "checksums.json":
                data = json.dumps([f for f in json.loads(data)["files"] if f[0] != "resolved_config.json"]).encode()
            got[str(p.relative_to(out))] = data
    return got


def digest(files: dict[str, bytes]) -> dict[str, str]:
    return {k: hashlib.sha256(v).hexdigest() for k, v in files.items()}


@pytest.fixture
def womd_in_bucket(s3, scenario_file, example_file) -> tuple[list[Path], list[str]]:
    """The two real records (a tf.Example and a Scenario file), on disk and in the bucket."""
    local = sorted([scenario_file, example_file], key=lambda p: p.name)
    return local, [s3.upload(p, f"womd/{p.name}") for p in local]


def test_the_bucket_gives_the_dataset_of_the_local_files(womd_in_bucket, tmp_path):
    local, remote = womd_in_bucket
    a = run(local, tmp_path / "local")
    b = run([remote[0].rsplit("/", 1)[0] + "/*.tfrecord"], tmp_path / "bucket")
    assert (a.num_samples, a.num_rejects, a.num_shards) == (b.num_samples, b.num_rejects, b.num_shards) == (2, 0, 2)
    assert validate_dataset(tmp_path / "bucket").ok
    # The same bytes but for the names: task names hash the input's path or URL, and source_file is it.
    renames = {task_name(p): task_name(u) for p, u in zip(local, remote)} | {str(p): u for p, u in zip(local, remote)}
    want = files_of(tmp_path / "local")
    got = files_of(tmp_path / "bucket")
    shards = {k: v for k, v in want.items() if k.startswith("shards/")}
    renamed = {}
    for k, v in shards.items():
        for old, new in renames.items():
            k = k.replace(old, new)
        renamed[k] = v
    assert digest({k: v for k, v in got.items() if k.startswith("shards/")}) == digest(renamed)  # byte for byte
    rows_bucket = read_manifest(tmp_path / "bucket").to_pylist()
    text = json.dumps(read_manifest(tmp_path / "local").to_pylist(), sort_keys=True)
    for old, new in renames.items():
        text = text.replace(old, new)
    assert json.loads(text) == rows_bucket
    assert [r["source_file"] for r in rows_bucket] == remote
    assert got["metadata.json"] == want["metadata.json"] and got["rejects.jsonl"] == want["rejects.jsonl"] == b""
    config = json.loads((tmp_path / "bucket" / "resolved_config.json").read_text())
    assert [i["path"] for i in config["inputs"]] == remote and config["config"]["inputs"] == [
        remote[0].rsplit("/", 1)[0] + "/*.tfrecord"]
    assert open_dataset(tmp_path / "bucket")[1]["scenario_id"] == "637f20cafde22ff8"


def test_faults_during_the_job_leave_the_dataset_of_a_clean_run(s3, fault_proxy, womd_in_bucket, tmp_path,
                                                                   monkeypatch):
    _, remote = womd_in_bucket
    run(remote, tmp_path / "clean", format="webdataset")
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")  # botocore's own retries off: occflow's retries do the work
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "10")
    monkeypatch.setenv("OCCFLOW_IO_RETRY_DELAY_S", "0")
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.rate = 0.3
    res = run(remote, tmp_path / "faulty", format="webdataset")
    assert res.num_rejects == 0 and res.num_samples == 2
    assert fault_proxy.injected >= 3, fault_proxy.counts
    assert digest(files_of(tmp_path / "faulty")) == digest(files_of(tmp_path / "clean"))


def test_a_changed_object_is_rasterized_anew(s3, womd_in_bucket, synth_tfrecord, tmp_path):
    _, remote = womd_in_bucket
    out = tmp_path / "ds"
    first = run(remote, out)
    again = run(remote, out)
    assert (again.tasks_run, again.tasks_skipped) == (0, 2)
    key = remote[1].split("/", 3)[3]  # the Scenario record's object
    s3.put(key, synth_tfrecord.read_bytes())  # new bytes under the same name
    changed = run(remote, out)
    assert (changed.tasks_run, changed.tasks_skipped) == (1, 1)
    assert changed.num_samples == first.num_samples - 1 + 4
    rows = read_manifest(out).to_pylist()
    assert sum(r["source_file"] == remote[1] for r in rows) == 4
    record = json.loads((out / "_parts" / f"{task_name(remote[1])}.json").read_text())
    assert set(record["fingerprint"]) == {"size", "etag"}
    assert record["fingerprint"]["size"] == synth_tfrecord.stat().st_size


def test_urls_with_secrets_and_urls_as_out_are_refused(s3, tmp_path):
    with pytest.raises(JobConfigError) as e:
        run([f"s3://{DUMMY_KEY_ID}:{DUMMY_SECRET}@{s3.name}/womd/a.tfrecord"], tmp_path / "ds")
    assert "refused" in str(e.value) and DUMMY_SECRET not in str(e.value)
    with pytest.raises(JobConfigError, match="matches no object"):
        run([s3.url("womd/*.tfrecord")], tmp_path / "ds")
    with pytest.raises(JobConfigError) as e:
        run([s3.url("womd/a.tfrecord")], f"s3://{DUMMY_KEY_ID}:{DUMMY_SECRET}@{s3.name}/datasets/womd")
    assert "refused" in str(e.value) and DUMMY_SECRET not in str(e.value)
    assert s3.keys() == []
    assert not (tmp_path / "ds").exists()


def _cli(args: list[str], env: dict[str, str], cwd: Path) -> subprocess.CompletedProcess:
    """The installed occflow-data command, run as a user runs it (its own process and environment)."""
    return subprocess.run([str(Path(sys.executable).parent / "occflow-data"), *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=300)


def test_cli_a_missing_object_is_one_line_naming_the_url(s3, womd_in_bucket, tmp_path):
    _, remote = womd_in_bucket
    missing = s3.url("womd/training.tfrecord-00000-of-01000")
    proc = _cli(["rasterize", missing, remote[0], "--out", str(tmp_path / "ds"), "-q"], s3.env, tmp_path)
    assert proc.returncode == 1, proc.stderr  # bad input (docs/BAD_INPUT.md), as a missing local file
    assert proc.stderr.splitlines() == [f"Error: input {missing}: looking it up: no such object or bucket (HTTP 404)"]
    assert not (tmp_path / "ds").exists()


def test_a_denied_object_is_one_line_naming_the_url(s3, fault_proxy, womd_in_bucket, tmp_path):
    _, remote = womd_in_bucket
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.deny = ("/womd/motion_data_one_scenario",)
    with pytest.raises(JobConfigError) as e:
        run(remote, tmp_path / "ds")
    assert str(e.value).startswith(f"input {remote[1]}: looking it up: access denied (") and "403" in str(e.value)
    assert "\n" not in str(e.value) and fault_proxy.counts["403"] == 1  # not retried
    assert not (tmp_path / "ds").exists()


def test_cli_writes_and_logs_no_credential(s3, womd_in_bucket, tmp_path):
    """The whole job with DEBUG logging: neither the secret key nor the session token appears in any file written
    or in anything printed (botocore's DEBUG lines print request headers, the token among them)."""
    _, remote = womd_in_bucket
    out = tmp_path / "ds"
    proc = _cli(["-vv", "rasterize", *remote, "--out", str(out), "--format", "webdataset"], s3.env, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "2 samples" in proc.stdout
    written = b"".join(p.read_bytes() for p in out.rglob("*") if p.is_file())
    assert len(list(out.rglob("*"))) > 5
    for secret in (DUMMY_SECRET, DUMMY_TOKEN):
        assert secret.encode() not in written
        assert secret not in proc.stdout and secret not in proc.stderr
    assert "DEBUG occflow_data" in proc.stderr or "INFO occflow_data" in proc.stderr  # -vv did log
    assert os.environ["AWS_SECRET_ACCESS_KEY"] == DUMMY_SECRET  # the job had the credentials


def test_an_outage_stops_the_job_rejecting_nothing_and_a_rerun_completes(s3, fault_proxy, womd_in_bucket, tmp_path,
                                                                        monkeypatch):
    from occflow_data.readers.womd import iter_scenarios
    from occflow_data.urls import ObjectStoreUnavailableError

    _, remote = womd_in_bucket
    run(remote, tmp_path / "clean")
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "2")
    monkeypatch.setenv("OCCFLOW_IO_RETRY_DELAY_S", "0")
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.fail_next("503", method="GET", path_part="motion_data_one_scenario", times=1000)
    errors: list = []
    with pytest.raises(ObjectStoreUnavailableError) as e:
        list(iter_scenarios(remote[1], on_error=errors.append))
    assert errors == [] and e.value.filename == remote[1]  # never a rejected record
    with pytest.raises(ObjectStoreUnavailableError, match="still failing after 2 attempts"):
        run(remote, tmp_path / "ds")
    assert not (tmp_path / "ds" / "rejects.jsonl").exists() and not (tmp_path / "ds" / "metadata.json").exists()
    fault_proxy._forced.clear()
    run(remote, tmp_path / "ds")
    assert digest(files_of(tmp_path / "ds")) == digest(files_of(tmp_path / "clean"))
