"""gs:// through the same layer: a loopback GCS emulator for reads, and credential errors that need no network."""

from __future__ import annotations

import json

import pytest

from occflow_data import urls
from occflow_data.jobs import JobConfigError
from occflow_data.jobs.inputs import expand_inputs, task_name
from occflow_data.readers.tfrecord import iter_records
from occflow_data.urls import ObjectAccessError, ObjectNotFoundError
from occflow_testing.object_store import loopback_only, offline_env


def test_gs_objects_stream_stat_and_glob_as_s3_objects_do(gcs, scenario_file, example_file):
    remote = [gcs.upload(p, f"womd/{p.name}") for p in (example_file, scenario_file)]
    for path, url in zip((example_file, scenario_file), remote):
        assert [(r.offset, r.data) for r in iter_records(url)] == [(r.offset, r.data) for r in iter_records(path)]
    fp = urls.fingerprint(remote[1])
    assert set(fp) == {"size", "generation"} and fp["size"] == scenario_file.stat().st_size
    assert expand_inputs((gcs.url("womd/*.tfrecord"),)) == remote
    assert task_name(remote[1]).startswith("motion_data_one_scenario.tfrecord-")
    with pytest.raises(JobConfigError, match=r"gs://.*/womd/nothing.tfrecord: looking it up: no such object"):
        expand_inputs((gcs.url("womd/nothing.tfrecord"),))
    with pytest.raises(ObjectNotFoundError):
        urls.stat(gcs.url("womd/nothing.tfrecord"))


def test_the_create_probe_catches_a_store_that_ignores_the_condition(gcs):
    """The emulator overwrites where GCS would refuse (ifGenerationMatch=0): only asking the store tells."""
    assert urls.supports_create_exclusive(gcs.url("lock"))  # gcsfs sends the condition
    assert not urls.probe_create_exclusive(gcs.url("ds"))  # this store does not honour it


@pytest.mark.parametrize("content", [None, "not json", json.dumps({
    "type": "service_account", "project_id": "p", "client_email": "x@p.iam.gserviceaccount.com",
    "private_key": "-----BEGIN PRIVATE KEY-----\nAAAA\n-----END PRIVATE KEY-----\n",
    "token_uri": "http://127.0.0.1:9/token"})])
def test_unusable_google_credentials_are_an_error_without_network(content, tmp_path, monkeypatch):
    """gcsfs alone would fall back to anonymous access and fail later with 401/403; here the credentials file named
    by GOOGLE_APPLICATION_CREDENTIALS must be usable, and saying it is not needs no network."""
    for k, v in offline_env(None).items():
        monkeypatch.setenv(k, v)
    path = tmp_path / "creds.json" if content is not None else tmp_path / "missing.json"
    if content is not None:
        path.write_text(content)
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(path))
    urls.forget_filesystems()
    url = "gs://waymo_open_dataset_motion_v_1_1_0/uncompressed/scenario/training/training.tfrecord-00000-of-01000"
    with loopback_only() as blocked:
        with pytest.raises(ObjectAccessError) as e:
            urls.stat(url)
        with pytest.raises(JobConfigError) as job:
            expand_inputs((url.rsplit("-", 3)[0] + "-*",))
    assert blocked.attempts == []
    assert e.value.filename == url and "GOOGLE_APPLICATION_CREDENTIALS" in e.value.strerror
    assert str(job.value).startswith("input gs://waymo_open_dataset_motion_v_1_1_0/")
    assert "credentials" in str(job.value)
    urls.forget_filesystems()


def test_signed_gs_urls_are_refused():
    url = "https://storage.googleapis.com/b/k.tfrecord?X-Goog-Algorithm=GOOG4-RSA-SHA256&X-Goog-Signature=0badc0de"
    with pytest.raises(JobConfigError) as e:
        expand_inputs((url,))
    assert "refused" in str(e.value) and "0badc0de" not in str(e.value)
