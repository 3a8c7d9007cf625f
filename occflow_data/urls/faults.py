"""What went wrong talking to an object store, and whether trying again can help: the one retry policy.

Transient faults — HTTP 5xx and 429, throttling codes (SlowDown), a connection refused / reset / timed out, a body
cut short — are retried with exponential backoff and jitter, a bounded number of times (RetryPolicy: 6 attempts,
0.25 s doubling between them (with jitter), at most 7.75 s of waiting in all; OCCFLOW_IO_ATTEMPTS and
OCCFLOW_IO_RETRY_DELAY_S change them). The storage libraries retry too, inside each attempt (botocore: 5 attempts
in its default mode; s3fs: 5 for connection errors, cut bodies and SlowDown), so a persistent outage of S3 costs up
to 6 x 5 requests per operation before the job stops (6 x 25 for connection errors and SlowDown; tests set
AWS_MAX_ATTEMPTS=1 to see this layer's retries alone). When the attempts are spent the fault is an
ObjectStoreUnavailableError (an OSError: the job fails, exit 3; it never becomes a rejected record).

Permanent faults are raised at once, one line naming the URL: ObjectNotFoundError (HTTP 404, no such bucket or
key), ObjectAccessError (HTTP 401/403, or no usable credentials). Every message goes through `redact`.

Faults are recognised by the names of the exception classes along the cause chain (botocore's ClientError with its
HTTP status, aiohttp's and botocore's connection errors, gcsfs's HttpError), so nothing here imports them.
"""

from __future__ import annotations

import errno
import logging
import os
import random
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from .names import redact

log = logging.getLogger(__name__)
T = TypeVar("T")

TRANSIENT, NOT_FOUND, DENIED, NO_CREDENTIALS = "transient", "not found", "denied", "no credentials"

_TRANSIENT_CLASSES = frozenset({
    "ConnectionError", "TimeoutError", "IncompleteRead", "IncompleteReadError", "ClientPayloadError",
    "ServerDisconnectedError", "ClientConnectionError", "ClientOSError", "ServerTimeoutError",
    "EndpointConnectionError", "ConnectionClosedError", "ReadTimeoutError", "ConnectTimeoutError",
    "ResponseStreamingError", "HTTPClientError", "FSTimeoutError", "ProtocolError", "ResponseParserError",
    "RemoteDisconnected", "ShortReadError", "TransportError", "FlexibleChecksumError", "ChecksumError",
})
_CREDENTIAL_CLASSES = frozenset({
    "NoCredentialsError", "PartialCredentialsError", "CredentialRetrievalError", "NoAuthTokenError",
    "DefaultCredentialsError", "RefreshError", "MalformedError", "InvalidConfigError", "ProfileNotFound",
})
_TRANSIENT_CODES = frozenset({
    "SlowDown", "Throttling", "ThrottlingException", "ThrottledException", "RequestThrottled", "TooManyRequests",
    "TooManyRequestsException", "RequestLimitExceeded", "RequestTimeout", "RequestTimeTooSkewed", "InternalError",
    "ServiceUnavailable", "BandwidthLimitExceeded", "OperationAborted",
})
_CREDENTIAL_CODES = frozenset({
    "InvalidAccessKeyId", "SignatureDoesNotMatch", "ExpiredToken", "InvalidToken", "TokenRefreshRequired",
    "AuthorizationHeaderMalformed", "InvalidClientTokenId", "UnrecognizedClientException",
})
_NOT_FOUND_CODES = frozenset({"NoSuchKey", "NoSuchBucket", "NotFound", "404"})
_TRANSIENT_ERRNOS = frozenset({
    errno.ECONNRESET, errno.ECONNREFUSED, errno.ECONNABORTED, errno.ETIMEDOUT, errno.EPIPE, errno.EHOSTUNREACH,
    errno.ENETUNREACH, errno.ENETDOWN, errno.ENETRESET, errno.EAGAIN,
})


class ObjectStoreError(OSError):
    """A remote object could not be read or written; `.kind` says why (TRANSIENT, NOT_FOUND, DENIED, ...)."""

    kind = "error"

    def __init__(self, errno_: int, reason: str, url: str):
        super().__init__(errno_, redact(reason), redact(url))


class ObjectNotFoundError(ObjectStoreError, FileNotFoundError):
    """No such object, prefix or bucket (HTTP 404)."""

    kind = NOT_FOUND


class ObjectAccessError(ObjectStoreError, PermissionError):
    """The store refused (HTTP 401/403), or no usable credentials were found."""

    kind = DENIED


class ObjectStoreUnavailableError(ObjectStoreError):
    """Transient faults went on through every attempt of the retry policy."""

    kind = TRANSIENT


class ShortReadError(OSError):
    """A ranged read returned fewer bytes than the object holds there (a body cut mid-stream): retried."""


def _status_and_code(e: BaseException) -> tuple[int | None, str | None]:
    """The HTTP status and error code an exception carries (botocore ClientError, gcsfs HttpError, aiohttp)."""
    response = getattr(e, "response", None)
    if isinstance(response, dict):  # botocore ClientError
        status = response.get("ResponseMetadata", {}).get("HTTPStatusCode")
        code = response.get("Error", {}).get("Code")
        return (int(status) if status is not None else None), (str(code) if code is not None else None)
    for attr in ("code", "status"):  # gcsfs HttpError.code, aiohttp ClientResponseError.status
        value = getattr(e, attr, None)
        if isinstance(value, int) and 100 <= value < 600:
            return value, None
    return None, None


def _kind_of_one(e: BaseException) -> str | None:
    names = {c.__name__ for c in type(e).__mro__}
    if names & _CREDENTIAL_CLASSES:
        return NO_CREDENTIALS
    status, code = _status_and_code(e)
    if code in _CREDENTIAL_CODES:
        return NO_CREDENTIALS
    if code in _TRANSIENT_CODES or (status is not None and (status >= 500 or status in (408, 429))):
        return TRANSIENT
    if status in (401, 403) or code == "AccessDenied":
        return DENIED
    if status == 404 or code in _NOT_FOUND_CODES:
        return NOT_FOUND
    if isinstance(e, ObjectStoreError):
        return e.kind
    if names & _TRANSIENT_CLASSES:
        return TRANSIENT
    if isinstance(e, FileNotFoundError):
        return NOT_FOUND
    if isinstance(e, PermissionError):
        return DENIED
    if isinstance(e, OSError) and e.errno in _TRANSIENT_ERRNOS:
        return TRANSIENT
    return None


def classify(e: BaseException) -> str | None:
    """TRANSIENT, NOT_FOUND, DENIED or NO_CREDENTIALS for a fault of a store, from `e` or its causes; None if it is
    none of these (a bug, a bad argument: not retried)."""
    seen: set[int] = set()
    node: BaseException | None = e
    while node is not None and id(node) not in seen and len(seen) < 16:
        seen.add(id(node))
        kind = _kind_of_one(node)
        if kind is not None:
            return kind
        node = node.__cause__ or node.__context__
    return None


def describe(e: BaseException) -> str:
    """A short, redacted account of a fault: its type, HTTP status and code when known, and message."""
    status, code = None, None
    node: BaseException | None = e
    for _ in range(16):
        if node is None:
            break
        status, code = _status_and_code(node)
        if status is not None or code is not None:
            break
        node = node.__cause__ or node.__context__
    http = f"HTTP {status}" if status is not None else ""
    if code:
        http = f"{http} {code}".strip()
    text = " ".join(str(e).split()) or type(e).__name__
    return redact(f"{type(e).__name__}{f' ({http})' if http else ''}: {text}"[:500])


@dataclass(frozen=True)
class RetryPolicy:
    """How often and how patiently a transient fault is retried: `attempts` in all, the k-th wait drawn uniformly
    from [0.5, 1] x min(max_delay_s, first_delay_s x 2^k) (jitter, so many workers do not retry in step)."""

    attempts: int = 6
    first_delay_s: float = 0.25
    max_delay_s: float = 8.0

    @classmethod
    def from_env(cls) -> RetryPolicy:
        """The default policy, with OCCFLOW_IO_ATTEMPTS / OCCFLOW_IO_RETRY_DELAY_S (first delay) when set."""
        policy = cls()
        attempts = os.environ.get("OCCFLOW_IO_ATTEMPTS")
        delay = os.environ.get("OCCFLOW_IO_RETRY_DELAY_S")
        try:
            return cls(max(1, int(attempts)) if attempts else policy.attempts,
                       max(0.0, float(delay)) if delay else policy.first_delay_s, policy.max_delay_s)
        except ValueError:
            log.warning("ignoring OCCFLOW_IO_ATTEMPTS=%r / OCCFLOW_IO_RETRY_DELAY_S=%r: not numbers", attempts, delay)
            return policy

    def delays(self) -> Iterator[float]:
        """The waits before attempts 2, 3, ..., `attempts`."""
        for k in range(self.attempts - 1):
            yield random.uniform(0.5, 1.0) * min(self.max_delay_s, self.first_delay_s * 2**k)


def permanent_error(e: BaseException, url: str, what: str, kind: str | None) -> ObjectStoreError | None:
    """The one-line error a permanent fault stands for (None if `kind` is not a store's fault)."""
    if kind == NOT_FOUND:
        return ObjectNotFoundError(errno.ENOENT, f"{what}: no such object or bucket (HTTP 404)", url)
    if kind == DENIED:
        return ObjectAccessError(errno.EACCES, f"{what}: access denied ({describe(e)}); the credentials in use may "
                                 "not do this", url)
    if kind == NO_CREDENTIALS:
        return ObjectAccessError(errno.EACCES, f"{what}: no usable credentials ({describe(e)}); set them the storage "
                                 "library's standard way (AWS_* variables or ~/.aws for s3://, "
                                 "GOOGLE_APPLICATION_CREDENTIALS for gs://)", url)
    return None


def with_retries(fn: Callable[[], T], url: str, what: str, policy: RetryPolicy | None = None,
                 on_retry: Callable[[BaseException], None] | None = None) -> T:
    """`fn()`, retried on transient faults by `policy`; a permanent fault or the last transient one is raised as an
    ObjectStoreError naming `url` and `what` was being done ("reading bytes 0-8388607"). Other errors pass as they
    are. `on_retry` is called with each fault before its retry (to reset state)."""
    policy = policy or RetryPolicy.from_env()
    delays = policy.delays()
    started = time.monotonic()
    attempt = 0
    while True:
        attempt += 1
        try:
            return fn()
        except Exception as e:
            kind = classify(e)
            if kind != TRANSIENT:
                err = permanent_error(e, url, what, kind)
                if err is None and isinstance(e, OSError) and not isinstance(e, ObjectStoreError):
                    err = ObjectStoreError(e.errno or errno.EIO, f"{what}: {describe(e)}", url)
                if err is None:
                    raise
                raise err from e
            delay = next(delays, None)
            if delay is None:
                raise ObjectStoreUnavailableError(
                    errno.EIO, f"{what}: still failing after {attempt} attempts over "
                    f"{time.monotonic() - started:.1f} s ({describe(e)})", url) from e
            log.info("%s: %s: transient fault (%s); attempt %d of %d in %.2f s", redact(url), what, describe(e),
                     attempt + 1, policy.attempts, delay)
            if on_retry is not None:
                on_retry(e)
            time.sleep(delay)
