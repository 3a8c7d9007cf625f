"""Object storage for tests, all on loopback: a real S3-protocol server (moto's), a bucket per test, dummy
credentials, a guard that refuses any connection off this machine, and a fault-injecting HTTP proxy.

Fixtures (registered for the whole suite by tests/conftest.py's pytest_plugins):
    s3_server    one moto server per session on 127.0.0.1 (a free port), stopped at the end
    s3           a fresh bucket, the process environment pointed at the server with dummy credentials
                 (DUMMY_SECRET, which tests grep for in what was written), the loopback guard on
    fault_proxy  a FaultProxy between the clients and the server; `s3.use_endpoint(proxy.endpoint)` routes to it
                 (`write_delay_s` slows every PUT / POST; `hold_next` stops one request until `release()`: a
                 client caught at a known point, to kill it there or to run a second one beside it)
    gcs          a fresh bucket of a GCS emulator (gcp-storage-emulator, one per session, STORAGE_EMULATOR_HOST set):
                 gs:// URLs through gcsfs with no network. The emulator ignores ifGenerationMatch (no conditional
                 create), unlike GCS.

Nothing here reaches the internet: the endpoint is loopback, instance metadata is disabled
(AWS_EC2_METADATA_DISABLED, NO_GCE_CHECK, metadata hosts on a closed loopback port), config and credential files
point nowhere, proxies are bypassed for loopback, and `loopback_only` makes any other connection (or name lookup)
fail in-process and records it.
"""

from __future__ import annotations

import contextlib
import http.client
import logging
import os
import random
import socket
import struct
import threading
import time
import uuid
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

# gcsfs >= 2026 asks Google's gRPC control API for each bucket's layout (its experimental HNS support, on by
# default, read once at import): from C code that `loopback_only` cannot see, to storage.googleapis.com whatever
# STORAGE_EMULATOR_HOST says. Off for the whole test session, before anything imports gcsfs.
os.environ["GCSFS_EXPERIMENTAL_ZB_HNS_SUPPORT"] = "false"

DUMMY_KEY_ID = "OCCFLOWTESTKEYID0000"
DUMMY_SECRET = "occflow-dummy-secret-9f2c4e7a1b"  # grep for it: it must appear in nothing the tools write
DUMMY_TOKEN = "occflow-dummy-session-token-5d1e8b"
_LOOPBACK_NAMES = {"127.0.0.1", "localhost", "::1", "ip6-localhost"}


def offline_env(endpoint: str | None) -> dict[str, str]:
    """Environment for clients of the loopback server: dummy credentials, no metadata services, no config files."""
    env = {
        "AWS_ACCESS_KEY_ID": DUMMY_KEY_ID,
        "AWS_SECRET_ACCESS_KEY": DUMMY_SECRET,
        "AWS_SESSION_TOKEN": DUMMY_TOKEN,
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_EC2_METADATA_DISABLED": "true",
        "AWS_CONFIG_FILE": "/nonexistent/occflow-test-aws-config",
        "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent/occflow-test-aws-credentials",
        "AWS_EC2_METADATA_SERVICE_ENDPOINT": "http://127.0.0.1:9",
        "NO_GCE_CHECK": "true",
        "GCE_METADATA_HOST": "127.0.0.1:9",
        "GCE_METADATA_IP": "127.0.0.1:9",
        "GCSFS_EXPERIMENTAL_ZB_HNS_SUPPORT": "false",
        "NO_PROXY": "127.0.0.1,localhost",
        "no_proxy": "127.0.0.1,localhost",
    }
    if endpoint is not None:
        env["AWS_ENDPOINT_URL"] = endpoint
    return env


_UNSET = ("AWS_PROFILE", "AWS_DEFAULT_PROFILE", "AWS_ROLE_ARN", "AWS_WEB_IDENTITY_TOKEN_FILE",
          "AWS_CONTAINER_CREDENTIALS_RELATIVE_URI", "AWS_CONTAINER_CREDENTIALS_FULL_URI", "AWS_ENDPOINT_URL_S3",
          "HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy", "ALL_PROXY", "all_proxy",
          "GOOGLE_APPLICATION_CREDENTIALS", "STORAGE_EMULATOR_HOST", "AWS_MAX_ATTEMPTS", "AWS_RETRY_MODE")


# --- the loopback guard --------------------------------------------------------------------------------------------

@dataclass
class Blocked:
    """Connections and name lookups the guard refused (empty when nothing tried to leave the machine)."""

    attempts: list[str] = field(default_factory=list)


def _is_loopback(host: object) -> bool:
    if host is None:
        return True
    host = host.decode() if isinstance(host, bytes) else str(host)
    return host in _LOOPBACK_NAMES or host.startswith("127.") or host == "0.0.0.0"


@contextlib.contextmanager
def loopback_only() -> Iterator[Blocked]:
    """Within the block, any connection or name lookup of this process to a non-loopback address fails (OSError
    ENETUNREACH) and is recorded."""
    blocked = Blocked()
    real_connect, real_connect_ex = socket.socket.connect, socket.socket.connect_ex
    real_getaddrinfo = socket.getaddrinfo

    def check(address: object) -> None:
        host = address[0] if isinstance(address, tuple) else None
        if isinstance(address, tuple) and not _is_loopback(host):
            blocked.attempts.append(f"connect {address!r}")
            raise OSError(101, f"test guard: no connection off loopback ({address!r})")

    def connect(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            check(address)
        return real_connect(self, address)

    def connect_ex(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            check(address)
        return real_connect_ex(self, address)

    def getaddrinfo(host, *args, **kwargs):
        if not _is_loopback(host):
            blocked.attempts.append(f"getaddrinfo {host!r}")
            raise socket.gaierror(socket.EAI_NONAME, f"test guard: no name lookup off loopback ({host!r})")
        return real_getaddrinfo(host, *args, **kwargs)

    socket.socket.connect, socket.socket.connect_ex = connect, connect_ex
    socket.getaddrinfo = getaddrinfo
    try:
        yield blocked
    finally:
        socket.socket.connect, socket.socket.connect_ex = real_connect, real_connect_ex
        socket.getaddrinfo = real_getaddrinfo


# --- the S3 server and a bucket ------------------------------------------------------------------------------------

class S3Server:
    """moto's S3-protocol server in a thread of this process, on 127.0.0.1 and a free port."""

    def __init__(self) -> None:
        from moto.server import ThreadedMotoServer

        logging.getLogger("werkzeug").setLevel(logging.ERROR)  # no line per request on stderr
        self._server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
        self._server.start()
        host, port = self._server.get_host_and_port()
        self.endpoint = f"http://{host}:{port}"

    def client(self):
        """A boto3 client straight to the server (for test set-up, not through occflow)."""
        import boto3

        return boto3.client("s3", endpoint_url=self.endpoint, region_name="us-east-1",
                            aws_access_key_id=DUMMY_KEY_ID, aws_secret_access_key=DUMMY_SECRET)

    def stop(self) -> None:
        self._server.stop()


class Bucket:
    """A bucket of the test server, and the environment its clients run in (`env`, also set in os.environ)."""

    def __init__(self, server: S3Server, monkeypatch: pytest.MonkeyPatch):
        self.server = server
        self.name = f"occflow-test-{uuid.uuid4().hex[:12]}"
        self._client = server.client()
        self._client.create_bucket(Bucket=self.name)
        self._monkeypatch = monkeypatch
        for var in _UNSET:
            monkeypatch.delenv(var, raising=False)
        self.use_endpoint(server.endpoint)

    def use_endpoint(self, endpoint: str) -> None:
        """Point clients (this process and the child processes given `env`) at `endpoint` (the server or a proxy)."""
        from occflow_data.urls import forget_filesystems

        self.endpoint = endpoint
        for k, v in offline_env(endpoint).items():
            self._monkeypatch.setenv(k, v)
        forget_filesystems()

    @property
    def env(self) -> dict[str, str]:
        """The whole environment for a child process (os.environ as set up for this bucket)."""
        return dict(os.environ)

    def url(self, key: str) -> str:
        return f"s3://{self.name}/{key}"

    def put(self, key: str, data: bytes) -> str:
        """Store `data` as `key` (straight to the server); returns its URL."""
        self._client.put_object(Bucket=self.name, Key=key, Body=data)
        return self.url(key)

    def upload(self, path: Path, key: str | None = None) -> str:
        """Store a local file (under its file name unless `key`); returns its URL."""
        return self.put(key or Path(path).name, Path(path).read_bytes())

    def get(self, key: str) -> bytes:
        return self._client.get_object(Bucket=self.name, Key=key)["Body"].read()

    def keys(self) -> list[str]:
        pages = self._client.get_paginator("list_objects_v2").paginate(Bucket=self.name)
        return sorted(o["Key"] for page in pages for o in page.get("Contents", []))


# --- the fault-injecting proxy -------------------------------------------------------------------------------------

_HOP_BY_HOP = {"connection", "keep-alive", "proxy-authenticate", "proxy-authorization", "te", "trailers",
               "transfer-encoding", "upgrade", "server", "date"}
_STATUS_FAULTS = {500: ("InternalError", "We encountered an internal error. Please try again."),
                  503: ("SlowDown", "Please reduce your request rate."),
                  429: ("TooManyRequests", "Too many requests.")}
FAULT_KINDS = ("500", "503", "429", "cut", "short", "reset", "lost")


class FaultProxy:
    """A loopback HTTP proxy in front of `upstream` that spoils a seeded fraction of the requests.

    Each request draws once from random.Random(seed): with probability `rate` it gets one of `kinds` (uniformly):
    "500" / "503" / "429" (an S3 error answer: InternalError, SlowDown, TooManyRequests), "cut" (the object's
    headers and half its body, then the connection closed: GET only), "short" (a well-formed answer whose body is
    half the range asked: GET only), "reset" (the connection closed without an answer, the request never relayed),
    "lost" (the request relayed and done, then the connection closed without its answer: a PUT that landed
    unbeknown). Requests whose path holds a string of `deny` get 403 AccessDenied every time; of `missing`, 404
    NoSuchKey. `counts` says what was injected.
    """

    def __init__(self, upstream: str, seed: int = 0, rate: float = 0.0, kinds: tuple[str, ...] = FAULT_KINDS,
                 deny: tuple[str, ...] = (), missing: tuple[str, ...] = ()):
        self.upstream = upstream.split("://", 1)[1]
        self.rate, self.kinds, self.deny, self.missing = rate, kinds, deny, missing
        self.write_delay_s = 0.0  # each PUT / POST waits this long before it is relayed (a slow link)
        self._holds: list[tuple[str, str, threading.Event, bool]] = []
        self._released = threading.Event()
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._forced: list[tuple[str, str, str]] = []
        self.counts: Counter[str] = Counter()
        proxy = self

        class Handler(_RelayHandler):
            owner = proxy

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self.endpoint = f"http://127.0.0.1:{self._server.server_address[1]}"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()

    def fail_next(self, kind: str, method: str = "GET", path_part: str = "", times: int = 1) -> None:
        """Give the next `times` requests of `method` whose path holds `path_part` the fault `kind` (before any
        drawn one)."""
        with self._lock:
            self._forced += [(kind, method, path_part)] * times

    def hold_next(self, method: str, path_part: str, relay: bool = True) -> threading.Event:
        """Stop the next request of `method` whose path holds `path_part` until `release()`: the returned event is
        set when it arrives (the client is then waiting at a known point, e.g. to be killed there). After the
        release it is relayed (`relay`) or its connection reset unanswered."""
        reached = threading.Event()
        with self._lock:
            self._holds.append((method, path_part, reached, relay))
        return reached

    def release(self) -> None:
        """Let held requests go on (see hold_next)."""
        self._released.set()

    def _held(self, method: str, path: str) -> bool | None:
        """For a request that matches a hold: wait for the release; whether to relay it. None: no hold."""
        with self._lock:
            match = next((h for h in self._holds if h[0] == method and h[1] in path), None)
            if match is None:
                return None
            self._holds.remove(match)
        match[2].set()
        self._released.wait(120)
        return match[3]

    def decide(self, method: str, path: str) -> str | None:
        """The fault for one request (None: relay it as it is)."""
        with self._lock:
            self.counts["requests"] += 1
            for i, (kind, m, part) in enumerate(self._forced):
                if m == method and part in path:
                    del self._forced[i]
                    self.counts[kind] += 1
                    return kind
            if any(d in path for d in self.deny):
                self.counts["403"] += 1
                return "403"
            if any(m in path for m in self.missing):
                self.counts["404"] += 1
                return "404"
            draw, pick = self._rng.random(), self._rng.choice(self.kinds)
            if draw >= self.rate or (pick in ("cut", "short") and method != "GET"):
                return None
            self.counts[pick] += 1
            return pick

    @property
    def injected(self) -> int:
        """Faults injected so far (403 / 404 answers not counted)."""
        return sum(self.counts[k] for k in FAULT_KINDS)

    def stop(self) -> None:
        self._released.set()
        self._server.shutdown()
        self._server.server_close()


class _RelayHandler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    owner: FaultProxy

    def log_message(self, format, *args) -> None:  # quiet
        pass

    def _body(self) -> bytes:
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            out = []
            while True:
                size = int(self.rfile.readline().split(b";")[0].strip() or b"0", 16)
                if size == 0:
                    while self.rfile.readline() not in (b"\r\n", b"\n", b""):
                        pass
                    return b"".join(out)
                out.append(self.rfile.read(size))
                self.rfile.readline()
        n = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(n) if n else b""

    def _error(self, status: int, code: str, message: str) -> None:
        body = (f'<?xml version="1.0" encoding="UTF-8"?>\n<Error><Code>{code}</Code><Message>{message}</Message>'
                f"<RequestId>occflow-fault</RequestId></Error>").encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/xml")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _reset(self) -> None:
        self.close_connection = True
        with contextlib.suppress(OSError):
            self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST
            self.connection.shutdown(socket.SHUT_RDWR)

    def _relay(self) -> None:
        body = self._body()
        if self.owner.write_delay_s and self.command in ("PUT", "POST"):
            time.sleep(self.owner.write_delay_s)
        if self.owner._held(self.command, self.path) is False:
            return self._reset()
        fault = self.owner.decide(self.command, self.path)
        if fault == "403":
            return self._error(403, "AccessDenied", "Access Denied")
        if fault == "404":
            return self._error(404, "NoSuchKey", "The specified key does not exist.")
        if fault in ("500", "503", "429"):
            return self._error(int(fault), *_STATUS_FAULTS[int(fault)])
        if fault == "reset":
            return self._reset()
        headers = {k: v for k, v in self.headers.items() if k.lower() not in _HOP_BY_HOP}
        if body or "Content-Length" in self.headers or self.headers.get("Transfer-Encoding"):
            headers["Content-Length"] = str(len(body))
        conn = http.client.HTTPConnection(self.owner.upstream, timeout=30)
        try:
            conn.request(self.command, self.path, body=body, headers=headers)
            resp = conn.getresponse()
            data = resp.read()
            out_headers = [(k, v) for k, v in resp.getheaders() if k.lower() not in _HOP_BY_HOP]
        finally:
            conn.close()
        if fault == "lost":
            return self._reset()
        if fault == "short" and len(data) > 1:
            data = data[: len(data) // 2]
        self.send_response(resp.status)
        for k, v in out_headers:
            if k.lower() == "content-length" and self.command != "HEAD":
                continue
            self.send_header(k, v)
        if self.command != "HEAD":
            self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        if self.command == "HEAD":
            return
        if fault == "cut" and len(data) > 1:
            self.wfile.write(data[: len(data) // 2])
            self.wfile.flush()
            return self._reset()
        self.wfile.write(data)

    do_GET = do_HEAD = do_PUT = do_POST = do_DELETE = _relay


# --- fixtures ------------------------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def s3_server() -> Iterator[S3Server]:
    """One loopback S3 server (moto) for the session; skips when moto is not installed."""
    pytest.importorskip("moto.server", reason="moto[server] (a test extra) is not installed")
    pytest.importorskip("s3fs", reason="s3fs (occflow[cloud]) is not installed")
    server = S3Server()
    yield server
    server.stop()


@pytest.fixture
def s3(s3_server: S3Server, monkeypatch: pytest.MonkeyPatch) -> Iterator[Bucket]:
    """A fresh bucket; os.environ pointed at the server with dummy credentials; off-loopback connections refused
    (the test fails if any was tried)."""
    bucket = Bucket(s3_server, monkeypatch)
    with loopback_only() as blocked:
        yield bucket
    from occflow_data.urls import forget_filesystems

    forget_filesystems()
    assert not blocked.attempts, f"tried to leave loopback: {blocked.attempts}"


class GCSEmulator:
    """gcp-storage-emulator on 127.0.0.1 and a free port, objects in memory."""

    def __init__(self) -> None:
        from gcp_storage_emulator.server import create_server

        logging.getLogger("gcp_storage_emulator").setLevel(logging.ERROR)
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        self._server = create_server("127.0.0.1", port, in_memory=True)
        self._server.start()
        self.endpoint = f"http://127.0.0.1:{port}"

    def stop(self) -> None:
        self._server.stop()


class GCSBucket:
    """A bucket of the emulator; os.environ points gcsfs at it (anonymous, no metadata server)."""

    def __init__(self, emulator: GCSEmulator, monkeypatch: pytest.MonkeyPatch):
        from occflow_data.urls import forget_filesystems

        for var in _UNSET:
            monkeypatch.delenv(var, raising=False)
        for k, v in offline_env(None).items():
            monkeypatch.setenv(k, v)
        monkeypatch.setenv("STORAGE_EMULATOR_HOST", emulator.endpoint)
        # google.auth reads NO_GCE_CHECK once, at import: without this each credential lookup asks the (closed)
        # metadata port 3 times with backoff before falling back to anonymous access
        import google.auth.compute_engine._metadata as gce_metadata

        monkeypatch.setattr(gce_metadata, "_NO_GCE_CHECK", True)
        monkeypatch.setenv("GOOGLE_CLOUD_PROJECT", "occflow-test")
        forget_filesystems()
        import gcsfs

        self._fs = gcsfs.GCSFileSystem(token="anon", project="occflow-test")
        self.name = f"occflow-test-{uuid.uuid4().hex[:12]}"
        self._fs.mkdir(self.name)

    def url(self, key: str) -> str:
        return f"gs://{self.name}/{key}"

    def put(self, key: str, data: bytes) -> str:
        self._fs.pipe_file(f"{self.name}/{key}", data)
        return self.url(key)

    def upload(self, path: Path, key: str | None = None) -> str:
        return self.put(key or Path(path).name, Path(path).read_bytes())

    def keys(self) -> list[str]:
        self._fs.invalidate_cache()
        return sorted(k.split("/", 1)[1] for k in self._fs.find(self.name))


@pytest.fixture(scope="session")
def gcs_emulator() -> Iterator[GCSEmulator]:
    """One loopback GCS emulator for the session; skips when it or gcsfs is not installed."""
    pytest.importorskip("gcp_storage_emulator", reason="gcp-storage-emulator (a test extra) is not installed")
    pytest.importorskip("gcsfs", reason="gcsfs (occflow[cloud]) is not installed")
    emulator = GCSEmulator()
    yield emulator
    emulator.stop()


@pytest.fixture
def gcs(gcs_emulator: GCSEmulator, monkeypatch: pytest.MonkeyPatch) -> Iterator[GCSBucket]:
    """A fresh bucket of the GCS emulator, the environment pointed at it, off-loopback connections refused."""
    with loopback_only() as blocked:
        yield GCSBucket(gcs_emulator, monkeypatch)
    from occflow_data.urls import forget_filesystems

    forget_filesystems()
    assert not blocked.attempts, f"tried to leave loopback: {blocked.attempts}"


@pytest.fixture
def fault_proxy(s3_server: S3Server) -> Iterator[FaultProxy]:
    """A FaultProxy in front of the server, injecting nothing until the test sets `rate` / `deny` / `missing`."""
    proxy = FaultProxy(s3_server.endpoint)
    yield proxy
    proxy.stop()
