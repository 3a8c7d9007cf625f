"""Which faults of a store are transient (retried) and which permanent, and the retry policy's bounds."""

from __future__ import annotations

import errno

import pytest

from occflow_data.urls import (
    ObjectAccessError,
    ObjectNotFoundError,
    ObjectStoreError,
    ObjectStoreUnavailableError,
    RetryPolicy,
    with_retries,
)
from occflow_data.urls.faults import DENIED, NO_CREDENTIALS, NOT_FOUND, TRANSIENT, classify

FAST = RetryPolicy(attempts=4, first_delay_s=0.0)


def _client_error(status: int, code: str):
    from botocore.exceptions import ClientError

    return ClientError({"Error": {"Code": code, "Message": "m"}, "ResponseMetadata": {"HTTPStatusCode": status}},
                       "GetObject")


def _caused(outer: BaseException, cause: BaseException) -> BaseException:
    outer.__cause__ = cause
    return outer


@pytest.mark.parametrize("make, kind", [
    (lambda: _client_error(500, "InternalError"), TRANSIENT),
    (lambda: _client_error(503, "SlowDown"), TRANSIENT),
    (lambda: _client_error(429, "TooManyRequests"), TRANSIENT),
    (lambda: _client_error(400, "RequestTimeout"), TRANSIENT),
    (lambda: _client_error(403, "AccessDenied"), DENIED),
    (lambda: _client_error(403, "InvalidAccessKeyId"), NO_CREDENTIALS),
    (lambda: _client_error(400, "ExpiredToken"), NO_CREDENTIALS),
    (lambda: _client_error(404, "NoSuchKey"), NOT_FOUND),
    (lambda: _client_error(404, "NoSuchBucket"), NOT_FOUND),
    (lambda: _caused(OSError(errno.EIO, "We encountered an internal error"), _client_error(500, "InternalError")),
     TRANSIENT),  # s3fs's translation of a 500 keeps the ClientError as its cause
    (lambda: FileNotFoundError("bucket/key"), NOT_FOUND),
    (lambda: PermissionError("Access Denied"), DENIED),
    (lambda: ConnectionResetError(errno.ECONNRESET, "reset"), TRANSIENT),
    (lambda: TimeoutError(), TRANSIENT),
    (lambda: ValueError("a bug"), None),
    (lambda: OSError(errno.EINVAL, "invalid"), None),
])
def test_classify(make, kind):
    assert classify(make()) == kind


def test_classify_library_exception_types():
    from aiohttp import ClientPayloadError, ServerDisconnectedError
    from botocore.exceptions import EndpointConnectionError, IncompleteReadError, NoCredentialsError

    assert classify(ClientPayloadError("Response payload is not completed")) == TRANSIENT
    assert classify(ServerDisconnectedError()) == TRANSIENT
    assert classify(EndpointConnectionError(endpoint_url="http://127.0.0.1:9")) == TRANSIENT
    assert classify(IncompleteReadError(actual_bytes=1, expected_bytes=2)) == TRANSIENT
    assert classify(NoCredentialsError()) == NO_CREDENTIALS


def test_transient_faults_are_retried_until_they_pass():
    calls = []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise _client_error(503, "SlowDown")
        return "ok"

    assert with_retries(flaky, "s3://b/k", "reading", FAST) == "ok"
    assert len(calls) == 3


def test_transient_faults_stop_after_the_policy_attempts():
    calls = []

    def down():
        calls.append(1)
        raise ConnectionResetError(errno.ECONNRESET, "Connection reset by peer")

    with pytest.raises(ObjectStoreUnavailableError) as e:
        with_retries(down, "s3://b/k", "reading bytes 0-9", FAST)
    assert len(calls) == FAST.attempts
    assert isinstance(e.value, OSError) and e.value.filename == "s3://b/k"
    assert "reading bytes 0-9: still failing after 4 attempts" in e.value.strerror


@pytest.mark.parametrize("fault, cls, words", [
    (lambda: _client_error(404, "NoSuchKey"), ObjectNotFoundError, "no such object"),
    (lambda: _client_error(403, "AccessDenied"), ObjectAccessError, "access denied (ClientError (HTTP 403"),
    (lambda: _client_error(403, "InvalidAccessKeyId"), ObjectAccessError, "no usable credentials"),
])
def test_permanent_faults_raise_at_once_naming_the_url(fault, cls, words):
    calls = []

    def fails():
        calls.append(1)
        raise fault()

    with pytest.raises(cls) as e:
        with_retries(fails, "s3://key:pw@b/k", "reading", FAST)
    assert len(calls) == 1
    assert e.value.filename == "s3://***@b/k" and words in e.value.strerror and "pw" not in str(e.value)


def test_other_errors_pass_unchanged_and_store_oserrors_name_the_url():
    with pytest.raises(ValueError, match="a bug"):
        with_retries(lambda: (_ for _ in ()).throw(ValueError("a bug")), "s3://b/k", "reading", FAST)
    with pytest.raises(ObjectStoreError) as e:
        with_retries(lambda: (_ for _ in ()).throw(OSError(errno.EINVAL, "The specified bucket is not valid.")),
                     "s3://b/k", "reading", FAST)
    assert e.value.filename == "s3://b/k" and "not valid" in e.value.strerror


def test_retry_policy_is_bounded_and_read_from_the_environment(monkeypatch):
    policy = RetryPolicy()
    waits = list(policy.delays())
    assert len(waits) == policy.attempts - 1 == 5
    assert all(w <= policy.max_delay_s for w in waits)
    assert sum(waits) <= 0.25 * (1 + 2 + 4 + 8 + 16)  # the stated bound: 7.75 s of waiting at most
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "2")
    monkeypatch.setenv("OCCFLOW_IO_RETRY_DELAY_S", "0.01")
    assert RetryPolicy.from_env() == RetryPolicy(2, 0.01, policy.max_delay_s)
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "many")
    assert RetryPolicy.from_env() == RetryPolicy()
