"""TFRecord frames streamed from an object store or any open file: the same records and the same CRC verdicts as
from a local file, whatever the network does."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from occflow_data.errors import CorruptRecordError, RecordFormatError
from occflow_data.readers.tfrecord import TFRecordWriter, iter_records, iter_records_from


def _records(source) -> list[tuple[int, int, bytes]]:
    return [(r.index, r.offset, r.data) for r in iter_records(source)]


def _verdicts(source) -> tuple[list[int], list[tuple[str, int | None, int | None, str]]]:
    errors: list = []
    good = [r.index for r in iter_records(source, on_corrupt=errors.append)]
    return good, [(type(e).__name__, e.record, e.offset, e.reason) for e in errors]


@pytest.fixture(scope="module")
def three_records(tmp_path_factory, scenario_file, example_file) -> tuple[Path, Path]:
    """A good 3-record file (both real records and a synthetic one) and a copy whose record 1 fails its CRC."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("three")
    synth = d / "synth.tfrecord"
    write_scenario_tfrecord(synth, generate_scenarios(1, seed=5))
    good = d / "good.tfrecord"
    with TFRecordWriter(good) as w:
        for src in (scenario_file, synth, example_file):
            w.write(next(iter_records(src)).data)
    raw = bytearray(good.read_bytes())
    second = list(iter_records(good))[1]
    raw[second.offset + 12 + len(second.data) // 2] ^= 0x40
    bad = d / "bad.tfrecord"
    bad.write_bytes(bytes(raw))
    return good, bad


def test_the_real_records_stream_from_the_bucket_as_from_disk(s3, scenario_file, example_file):
    for path in (scenario_file, example_file):
        assert _records(s3.upload(path)) == _records(path)


def test_a_damaged_object_gets_the_verdicts_of_the_damaged_file(s3, three_records):
    good, bad = three_records
    assert _verdicts(s3.upload(good)) == _verdicts(good) == ([0, 1, 2], [])
    local = _verdicts(bad)
    assert local[0] == [0, 2] and local[1][0][:3] == ("CorruptRecordError", 1, list(iter_records(good))[1].offset)
    assert _verdicts(s3.upload(bad)) == local
    truncated = good.read_bytes()[:-5]
    url = s3.put("truncated.tfrecord", truncated)
    errors: list = []
    assert [r.index for r in iter_records(url, on_corrupt=errors.append)] == [0, 1]
    assert isinstance(errors[0], CorruptRecordError) and errors[0].path == url
    assert "truncated record" in errors[0].reason


def test_faults_never_turn_into_a_corrupt_record(s3, fault_proxy, three_records, monkeypatch):
    good, _ = three_records
    url = s3.upload(good)
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "1")
    monkeypatch.setenv("OCCFLOW_IO_ATTEMPTS", "10")
    monkeypatch.setenv("OCCFLOW_IO_RETRY_DELAY_S", "0")
    s3.use_endpoint(fault_proxy.endpoint)
    fault_proxy.rate = 0.4
    expected = _verdicts(good)
    for _ in range(4):
        assert _verdicts(url) == expected
    assert fault_proxy.injected >= 3, fault_proxy.counts


def test_empty_and_gzip_objects_are_named(s3):
    with pytest.raises(RecordFormatError, match="empty file") as e:
        list(iter_records(s3.put("empty.tfrecord", b"")))
    assert e.value.path == s3.url("empty.tfrecord")
    with pytest.raises(RecordFormatError, match="gzip"):
        list(iter_records(s3.put("z.tfrecord.gz", b"\x1f\x8b" + b"\x00" * 40)))


def test_records_from_an_open_file_with_or_without_its_size(three_records):
    good, bad = three_records
    data = good.read_bytes()
    want = _records(good)
    for size in (len(data), None):
        got = [(r.index, r.offset, r.data) for r in iter_records_from(io.BytesIO(data), "stream", size)]
        assert got == want
    errors: list = []
    got = [r.index for r in iter_records_from(io.BytesIO(bad.read_bytes()), "stream", None, errors.append)]
    assert got == [0, 2] and [type(e).__name__ for e in errors] == ["CorruptRecordError"]
    errors = []
    list(iter_records_from(io.BytesIO(data[:-5]), "stream", None, errors.append))
    assert errors[0].record == 2 and "end of file inside the frame" in errors[0].reason
    with pytest.raises(RecordFormatError, match="empty file"):
        list(iter_records_from(io.BytesIO(b""), "stream", None))
