"""Streaming reads of objects: exact bytes in any read pattern, bounded memory, and faults that never show."""

from __future__ import annotations

import io
import random

import pytest

from occflow_data import urls
from occflow_data.urls import ObjectStoreUnavailableError, RetryPolicy

FAST = RetryPolicy(attempts=8, first_delay_s=0.0)


@pytest.fixture
def blob(s3) -> tuple[str, bytes]:
    data = random.Random(0).randbytes(3_000_001)
    return s3.put("blob.bin", data), data


def test_reads_of_any_size_and_seeks_give_the_bytes(blob):
    url, data = blob
    rng = random.Random(1)
    with urls.open_read(url, chunk_bytes=256 << 10) as f:
        assert f.read(12) == data[:12]
        pos = 12
        while pos < len(data):
            n = rng.choice((1, 12, 4096, 300_000, 700_000))
            assert f.read(n) == data[pos:pos + n]
            pos = min(len(data), pos + n)
            assert f.tell() == pos
        assert f.read(10) == b""
        f.seek(1_000_000)
        assert f.read(5) == data[1_000_000:1_000_005]
        f.seek(-7, io.SEEK_END)
        assert f.read() == data[-7:]
        f.seek(100)
        assert f.read(10) == data[100:110]  # backwards too


def test_memory_stays_within_two_chunks_and_a_small_first_read_fetches_little(blob):
    url, data = blob
    chunk = 256 << 10
    with urls.open_read(url, chunk_bytes=chunk) as f:
        assert f.read(12) == data[:12]
        assert f.requests == 1 and len(f._buf) <= 64 << 10  # a first look costs one small request
        biggest = 0
        while f.read(4096):
            biggest = max(biggest, len(f._buf))
        assert biggest <= 2 * chunk
    assert f.closed


def test_faults_of_every_kind_never_change_the_bytes(s3, fault_proxy, blob, monkeypatch):
    url, data = blob
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")  # botocore's own retries off: this layer's retries do the work
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.rate = 0.35
    for _ in range(3):
        with urls.open_read(url, FAST, chunk_bytes=256 << 10) as f:
            got = b"".join(iter(lambda: f.read(70_000), b""))
        assert got == data
    assert fault_proxy.injected >= 5, fault_proxy.counts
    assert {"short", "cut", "reset", "500", "503", "429"} & set(fault_proxy.counts)


def test_a_short_body_is_caught_by_its_length(s3, fault_proxy, blob, monkeypatch):
    """A well-formed answer with half the range (a misbehaving proxy): with botocore's checksum validation off,
    nothing but the length check can tell; the range is fetched again."""
    url, data = blob
    monkeypatch.setenv("AWS_RESPONSE_CHECKSUM_VALIDATION", "when_required")
    s3.use_endpoint(fault_proxy.endpoint)
    size = urls.stat(url).size
    fault_proxy.fail_next("short", times=2)
    with urls.open_read(url, FAST, size=size, chunk_bytes=512 << 10) as f:
        assert f.read(100) == data[:100]
        assert f.read() == data[100:]
    assert fault_proxy.counts["short"] == 2 and f.requests == 4


def test_an_outage_through_every_retry_is_an_error_naming_the_url(s3, fault_proxy, blob, monkeypatch):
    url, _ = blob
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")
    s3.use_endpoint(fault_proxy.endpoint)
    size = urls.stat(url).size
    fault_proxy.rate, fault_proxy.kinds = 1.0, ("500",)
    with pytest.raises(ObjectStoreUnavailableError) as e:
        with urls.open_read(url, RetryPolicy(attempts=3, first_delay_s=0.0), size=size) as f:
            f.read(100)
    assert e.value.filename == url
    assert "reading bytes 0-65535: still failing after 3 attempts" in e.value.strerror
    assert "HTTP 500" in e.value.strerror
    assert fault_proxy.counts["500"] == 3
