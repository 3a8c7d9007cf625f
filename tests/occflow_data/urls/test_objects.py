"""The file operations of occflow_data.urls against a real S3-protocol server on loopback (moto), and locally."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from occflow_data import urls
from occflow_data.urls import ObjectAccessError, ObjectNotFoundError, RetryPolicy

FAST = RetryPolicy(attempts=3, first_delay_s=0.0)


def test_stat_fingerprint_and_exists(s3):
    url = s3.put("dir/a.bin", b"x" * 1000)
    info = urls.stat(url)
    assert (info.url, info.size, info.is_file) == (url, 1000, True)
    assert info.etag and info.mtime_ns is None
    assert urls.fingerprint(url) == {"size": 1000, "etag": info.etag}
    assert urls.exists(url) and urls.exists(s3.url("dir")) and not urls.exists(s3.url("dir/b.bin"))
    assert not urls.stat(s3.url("dir")).is_file  # a prefix


def test_fingerprint_changes_when_an_object_is_rewritten_with_the_same_size(s3):
    url = s3.put("a.bin", b"x" * 1000)
    before = urls.fingerprint(url)
    assert urls.fingerprint(url) == before  # fresh each time, and stable
    s3.put("a.bin", b"y" * 1000)
    after = urls.fingerprint(url)
    assert after["size"] == before["size"] and after != before


def test_expand_globs_and_names(s3):
    for key in ("womd/training.tfrecord-00000", "womd/training.tfrecord-00001", "womd/validation.tfrecord-00000",
                "womd/sub/training.tfrecord-00002", "other/training.tfrecord-00003"):
        s3.put(key, b"data")
    assert urls.expand(s3.url("womd/training.tfrecord-*")) == [s3.url("womd/training.tfrecord-00000"),
                                                               s3.url("womd/training.tfrecord-00001")]
    assert urls.expand(s3.url("womd/**/training.tfrecord-*")) == [
        s3.url("womd/sub/training.tfrecord-00002"), s3.url("womd/training.tfrecord-00000"),
        s3.url("womd/training.tfrecord-00001")]
    assert urls.expand(s3.url("womd/validation.tfrecord-00000")) == [s3.url("womd/validation.tfrecord-00000")]
    assert urls.expand(s3.url("womd/nothing-*")) == []
    with pytest.raises(ObjectNotFoundError, match="no such object"):
        urls.expand(s3.url("womd/missing.tfrecord"))
    with pytest.raises(ObjectNotFoundError, match="a prefix"):
        urls.expand(s3.url("womd"))


def test_list_prefix_write_read_and_delete_exact_names(s3):
    a = s3.url("ds/shards/t-00000.tar")
    urls.write_whole(a, b"shard 0")
    urls.write_whole(s3.url("ds/shards/t-00000.tar.bak"), b"a user's copy")
    urls.write_whole(s3.url("ds/_parts/t.json"), b"{}")
    assert urls.read_whole(a) == b"shard 0"
    listed = urls.list_prefix(s3.url("ds"))
    assert [i.url for i in listed] == [s3.url("ds/_parts/t.json"), s3.url("ds/shards/t-00000.tar"),
                                       s3.url("ds/shards/t-00000.tar.bak")]
    assert [i.size for i in listed] == [2, 7, 13]
    urls.delete([a, s3.url("ds/shards/never-written.tar")])
    assert s3.keys() == ["ds/_parts/t.json", "ds/shards/t-00000.tar.bak"]  # exact names only
    assert urls.list_prefix(s3.url("nothing-here")) == []


def test_create_exclusive_refuses_a_second_writer(s3, tmp_path):
    lock = s3.url("ds/_writer.lock")
    assert urls.supports_create_exclusive(lock)
    assert urls.create_exclusive(lock, b"writer 1")
    assert not urls.create_exclusive(lock, b"writer 2")
    assert s3.get("ds/_writer.lock") == b"writer 1"
    assert urls.probe_create_exclusive(s3.url("ds"))  # moto honours If-None-Match: *
    assert s3.keys() == ["ds/_writer.lock"]  # the probe removed its object
    local = tmp_path / "_writer.lock"
    assert urls.create_exclusive(str(local), b"writer 1") and not urls.create_exclusive(str(local), b"writer 2")
    assert local.read_bytes() == b"writer 1" and sorted(p.name for p in tmp_path.iterdir()) == ["_writer.lock"]


def test_a_retried_create_that_had_landed_is_still_ours(s3, fault_proxy):
    """The first PUT lands but its answer is lost (the connection reset after it): the retry (botocore's own, here)
    meets a 412, and the object read back tells its own bytes from another writer's."""
    s3.use_endpoint(fault_proxy.endpoint)
    lock = s3.url("ds/_writer.lock")
    fault_proxy.fail_next("lost", method="PUT", path_part="_writer.lock")
    assert urls.create_exclusive(lock, b"token-1", FAST)
    assert fault_proxy.counts["lost"] == 1 and s3.get("ds/_writer.lock") == b"token-1"


def test_permanent_faults_are_one_line_naming_the_url(s3, fault_proxy):
    url = s3.put("secret-dir/a.tfrecord", b"data")
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.deny = ("secret-dir",)
    with pytest.raises(ObjectAccessError) as e:
        urls.stat(url, FAST)
    assert e.value.filename == url and "access denied" in e.value.strerror and "403" in e.value.strerror
    assert "\n" not in str(e.value)
    assert fault_proxy.counts["403"] == 1  # not retried
    with pytest.raises(ObjectNotFoundError) as e:
        urls.stat(s3.url("no/such.tfrecord"), FAST)
    assert e.value.filename == s3.url("no/such.tfrecord")
    with pytest.raises(ObjectNotFoundError):
        urls.stat("s3://occflow-no-such-bucket-0000/a.tfrecord", FAST)


def test_no_credentials_is_an_error_and_instance_metadata_is_never_asked(s3, monkeypatch):
    """Without credentials botocore would walk its chain down to the EC2 instance metadata service; with
    AWS_EC2_METADATA_DISABLED it must not, and the error says what is missing."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(4)
    listener.settimeout(0.2)
    accepted = []

    def serve():
        try:
            while True:
                accepted.append(listener.accept())
        except OSError:
            return

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    for var in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN"):
        monkeypatch.delenv(var)
    monkeypatch.setenv("AWS_EC2_METADATA_SERVICE_ENDPOINT", f"http://127.0.0.1:{listener.getsockname()[1]}")
    urls.forget_filesystems()
    with pytest.raises(ObjectAccessError) as e:
        urls.stat(s3.url("a.tfrecord"), FAST)
    listener.close()
    thread.join(2)
    assert "no usable credentials" in e.value.strerror and e.value.filename == s3.url("a.tfrecord")
    assert accepted == []  # the metadata endpoint was never contacted


def test_local_paths_need_no_fsspec(tmp_path, synth_tfrecord):
    """With fsspec unimportable (as without the cloud extra), every operation on local paths works."""
    code = (
        "import sys; sys.modules['fsspec'] = None  # any import of fsspec now fails\n"
        "from occflow_data import urls; from occflow_data.readers.tfrecord import iter_records\n"
        f"p = {str(synth_tfrecord)!r}\n"
        "assert urls.stat(p).is_file and urls.exists(p) and urls.fingerprint is not None\n"
        "assert len(list(iter_records(p))) == 4\n"
        f"urls.write_whole({str(tmp_path / 'x.bin')!r}, b'1'); urls.create_exclusive({str(tmp_path / 'y')!r}, b'2')\n"
        "from occflow_data.jobs.inputs import expand_inputs, input_fingerprint\n"
        "assert input_fingerprint(expand_inputs((p,))[0])['size'] > 0\n"
        "try:\n    urls.stat('s3://bucket/key')\nexcept urls.ObjectStoreError as e:\n    print(e)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[3])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "URLs need fsspec: pip install 'occflow[cloud]'" in proc.stdout and "s3://bucket/key" in proc.stdout
