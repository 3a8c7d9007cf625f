"""URLs told from paths, and secrets in URLs refused or redacted (no server needed)."""

from __future__ import annotations

import pytest

from occflow_data.urls import SecretInURLError, basename, check_url, is_url, local_path, protocol, redact
from occflow_data.urls.names import secrets_in


@pytest.mark.parametrize("text, url, proto, name", [
    ("s3://bucket/dir/training.tfrecord-00000-of-01000", True, "s3", "training.tfrecord-00000-of-01000"),
    ("gs://waymo_open_dataset_motion_v_1_1_0/uncompressed/scenario/training/training.tfrecord-00001-of-01000",
     True, "gs", "training.tfrecord-00001-of-01000"),
    ("GS://Bucket/Key", True, "gs", "Key"),
    ("simplecache::s3://bucket/a.tfrecord", True, "s3", "a.tfrecord"),
    ("https://host/data/f.tfrecord?alt=media", True, "https", "f.tfrecord"),
    ("file:///tmp/x.tfrecord", False, "file", "x.tfrecord"),
    ("/tmp/x.tfrecord", False, None, "x.tfrecord"),
    ("relative/dir/x.tfrecord", False, None, "x.tfrecord"),
    ("weird:name.tfrecord", False, None, "weird:name.tfrecord"),
])
def test_urls_are_told_from_paths(text, url, proto, name):
    assert is_url(text) is url
    assert protocol(text) == proto
    assert basename(text) == name


def test_file_urls_are_local_paths():
    assert local_path("file:///tmp/x.tfrecord") == "/tmp/x.tfrecord"
    assert local_path("/tmp/x.tfrecord") == "/tmp/x.tfrecord"
    assert local_path("s3://b/k") == "s3://b/k"
    assert not is_url(None) and not is_url(3)


@pytest.mark.parametrize("url, what, secret", [
    ("s3://AKIAEXAMPLE:wJalrXUtnFEMI@bucket/key", "a password", "wJalrXUtnFEMI"),
    ("https://bucket.s3.amazonaws.com/k?X-Amz-Algorithm=AWS4-HMAC-SHA256&X-Amz-Credential=AKIA%2F20261221"
     "&X-Amz-Signature=abcdef0123&X-Amz-Security-Token=FQoGZXIvYXdz", "X-Amz-Signature", "abcdef0123"),
    ("https://storage.googleapis.com/b/k?X-Goog-Signature=0badc0ffee&X-Goog-Credential=sa%40p", "X-Goog-Signature",
     "0badc0ffee"),
    ("https://acct.blob.core.windows.net/c/k?sv=2022-11-02&se=2026-12-31&sig=SAS0sig0value", "sig", "SAS0sig0value"),
    ("https://host/k?token=tok3n-value", "token", "tok3n-value"),
    ("gs://bucket/k?access_token=ya29.secretvalue", "access_token", "ya29.secretvalue"),
    ("simplecache::s3://user:hunter2@bucket/k", "a password", "hunter2"),
])
def test_urls_carrying_secrets_are_refused_without_repeating_them(url, what, secret):
    assert any(what in found for found in secrets_in(url))
    with pytest.raises(SecretInURLError) as e:
        check_url(url)
    message = str(e.value)
    assert "refused" in message and secret not in message
    assert secret not in redact(url) and "***" in redact(url)


def test_urls_without_secrets_pass_unchanged():
    for url in ("s3://bucket/key", "gs://b/dir/*.tfrecord", "https://host/f?alt=media&generation=3",
                "sftp://user@host/path"):  # a user name alone is no secret (it is still redacted in messages)
        assert check_url(url) == url
    assert redact("https://host/f?alt=media") == "https://host/f?alt=media"
    assert redact("sftp://user@host/path") == "sftp://***@host/path"


def test_redact_cleans_urls_inside_free_text():
    text = ("GET failed for s3://key:s3cr3t@bkt/a.tfrecord (retrying), then "
            "https://h/k?Signature=xyz&Expires=1 'and' gs://plain/key.")
    out = redact(text)
    assert "s3cr3t" not in out and "xyz" not in out
    assert "s3://***@bkt/a.tfrecord" in out and "Signature=***&Expires=1" in out and "gs://plain/key." in out
