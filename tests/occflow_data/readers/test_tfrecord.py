"""TFRecord framing: round trips, checksums against known values, and every kind of damage named precisely."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from occflow_data.errors import CorruptRecordError, RecordFormatError
from occflow_data.readers.tfrecord import Record, TFRecordWriter, iter_records, masked_crc32c

PAYLOADS = [b"first", b"", b"\x00" * 1000, bytes(range(256)) * 3]


def _frame_offsets(payloads: list[bytes]) -> list[int]:
    offsets, pos = [], 0
    for p in payloads:
        offsets.append(pos)
        pos += 16 + len(p)
    return offsets


@pytest.fixture
def small_file(tmp_path: Path) -> Path:
    path = tmp_path / "four.tfrecord"
    with TFRecordWriter(path) as w:
        for p in PAYLOADS:
            w.write(p)
    return path


def test_masked_crc32c_known_values():
    # CRC-32C("123456789") = 0xE3069283 (the Castagnoli check value); CRC-32C("") = 0.
    c = 0xE3069283
    assert masked_crc32c(b"123456789") == ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF
    assert masked_crc32c(b"") == 0xA282EAD8


def test_round_trip_indices_offsets_and_bytes(small_file: Path):
    records = list(iter_records(small_file))
    assert records == [Record(i, o, p) for i, (o, p) in enumerate(zip(_frame_offsets(PAYLOADS), PAYLOADS))]
    assert small_file.stat().st_size == sum(16 + len(p) for p in PAYLOADS)
    # Frame layout: uint64 length, masked crc of the length bytes, data, masked crc of the data.
    raw = small_file.read_bytes()
    assert raw[:8] == struct.pack("<Q", 5)
    assert raw[8:12] == struct.pack("<I", masked_crc32c(struct.pack("<Q", 5)))
    assert raw[12:17] == b"first"
    assert raw[17:21] == struct.pack("<I", masked_crc32c(b"first"))


def test_writer_leaves_no_file_on_error(tmp_path: Path):
    path = tmp_path / "never.tfrecord"
    with pytest.raises(RuntimeError):
        with TFRecordWriter(path) as w:
            w.write(b"x")
            raise RuntimeError("boom")
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def test_real_scenario_file_framing(scenario_file: Path):
    records = list(iter_records(scenario_file))
    assert [(r.index, r.offset, len(r.data)) for r in records] == [(0, 0, scenario_file.stat().st_size - 16)]


def _damage(src: Path, dst: Path, pos: int | None = None, truncate: int | None = None, append: bytes = b"") -> Path:
    raw = bytearray(src.read_bytes())
    if pos is not None:
        raw[pos] ^= 0x40
    if truncate is not None:
        raw = raw[:truncate]
    dst.write_bytes(bytes(raw) + append)
    return dst


def test_flipped_data_byte_names_record_and_offset(small_file: Path, tmp_path: Path):
    off = _frame_offsets(PAYLOADS)
    bad = _damage(small_file, tmp_path / "bad", pos=off[2] + 12 + 500)
    it = iter_records(bad)
    assert next(it).data == PAYLOADS[0]
    assert next(it).data == PAYLOADS[1]
    with pytest.raises(CorruptRecordError) as e:
        next(it)
    assert (e.value.path, e.value.record, e.value.offset) == (str(bad), 2, off[2])
    assert "data checksum mismatch" in e.value.reason
    assert str(bad) in str(e.value) and "record 2" in str(e.value) and f"byte offset {off[2]}" in str(e.value)


def test_data_crc_error_can_be_skipped(small_file: Path, tmp_path: Path):
    off = _frame_offsets(PAYLOADS)
    bad = _damage(small_file, tmp_path / "bad", pos=off[2] + 12 + 1)
    errors: list[CorruptRecordError] = []
    got = [r.index for r in iter_records(bad, on_corrupt=errors.append)]
    assert got == [0, 1, 3]
    assert [(e.record, e.offset) for e in errors] == [(2, off[2])]


def test_flipped_length_byte_stops_with_length_checksum_error(small_file: Path, tmp_path: Path):
    off = _frame_offsets(PAYLOADS)
    bad = _damage(small_file, tmp_path / "bad", pos=off[1] + 0)
    errors: list[CorruptRecordError] = []
    assert [r.index for r in iter_records(bad, on_corrupt=errors.append)] == [0]
    assert [(e.record, e.offset) for e in errors] == [(1, off[1])]
    assert "length checksum mismatch" in errors[0].reason


def test_truncated_file(small_file: Path, tmp_path: Path):
    off = _frame_offsets(PAYLOADS)
    size = small_file.stat().st_size
    bad = _damage(small_file, tmp_path / "bad", truncate=size - 3)
    with pytest.raises(CorruptRecordError, match="truncated record") as e:
        list(iter_records(bad))
    assert (e.value.record, e.value.offset) == (3, off[3])
    short_header = _damage(small_file, tmp_path / "bad2", truncate=off[3] + 5)
    with pytest.raises(CorruptRecordError, match="truncated frame header: 5 of 12") as e:
        list(iter_records(short_header))
    assert (e.value.record, e.value.offset) == (3, off[3])


def test_trailing_garbage_after_good_records(small_file: Path, tmp_path: Path):
    bad = _damage(small_file, tmp_path / "bad", append=b"this is not a frame at all")
    records = []
    with pytest.raises(CorruptRecordError, match="length checksum mismatch") as e:
        for r in iter_records(bad):
            records.append(r)
    assert len(records) == 4
    assert (e.value.record, e.value.offset) == (4, small_file.stat().st_size)


def test_garbage_file(tmp_path: Path):
    bad = tmp_path / "garbage.bin"
    bad.write_bytes(b"PK\x03\x04" + bytes(range(200)))
    with pytest.raises(CorruptRecordError) as e:
        list(iter_records(bad))
    assert (e.value.record, e.value.offset) == (0, 0)


def test_empty_file_is_an_error(tmp_path: Path):
    empty = tmp_path / "empty.tfrecord"
    empty.write_bytes(b"")
    with pytest.raises(RecordFormatError, match="empty file: no records") as e:
        list(iter_records(empty))
    assert e.value.path == str(empty)


def test_gzip_file_is_named(tmp_path: Path):
    import gzip

    path = tmp_path / "z.tfrecord.gz"
    path.write_bytes(gzip.compress(b"\x00" * 100))
    with pytest.raises(RecordFormatError, match="gzip"):
        list(iter_records(path))
