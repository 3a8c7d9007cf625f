"""Hostile shards: sizes checked before allocating, no inflation beyond them, paths confined to the dataset."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from occflow_data.errors import ShardError
from occflow_data.storage import open_dataset, read_manifest, validate_dataset, write_manifest
from occflow_data.storage.blob import BlobError, compress, decompress, frame_content_size, pack_blob, unpack_blob
from occflow_data.storage.encoding import decode_raster, encode_raster
from occflow_data.storage.layout import decode_member


def test_a_frame_must_declare_exactly_what_its_reader_expects():
    frame = compress(np.zeros(1 << 16, np.uint8))
    assert frame_content_size(frame) == 1 << 16
    assert len(decompress(frame, 1 << 16)) == 1 << 16
    with pytest.raises(BlobError, match="declares 65536 bytes, expected 100"):
        decompress(frame, 100)  # a zip bomb for a 100-byte part is refused before inflating
    with pytest.raises(BlobError, match="not a zstd frame"):
        decompress(b"\x00" * 16, 16)
    with pytest.raises(BlobError, match="is empty"):
        decompress(b"", 4)


def test_header_lengths_and_part_sizes_are_checked():
    blob = encode_raster(np.ones((2, 8, 8), np.float32), channel_axis=0)
    with pytest.raises(BlobError, match="does not fit"):
        unpack_blob(blob[:4] + (10**9).to_bytes(4, "little") + blob[8:])
    with pytest.raises(BlobError, match="describes"):
        unpack_blob(blob + b"x")
    header, parts = unpack_blob(blob)
    huge = {**{k: v for k, v in header.items() if k != "parts"}, "shape": [2, 1 << 20, 1 << 20]}
    with pytest.raises(BlobError, match="too big"):
        decode_raster(*unpack_blob(pack_blob(huge, [bytes(p) for p in parts])))
    with pytest.raises(BlobError, match="expected"):
        decode_raster(header, parts, expect_shape=(2, 8, 9))


def test_group_fields_are_bounded(builders):
    a = np.zeros((3, 16, 16), np.float32)
    a[1, 2:5, 3:9] = 1.0
    header, parts = unpack_blob(encode_raster(a, channel_axis=0, groups=[[0, 1, 2]]))
    bad = dict(header)
    bad["groups"] = [{**header["groups"][0], "nplanes": 1 << 19}]
    with pytest.raises(BlobError, match="inflate|declares|not a count"):
        decode_raster(bad, parts)
    bad["groups"] = [{**header["groups"][0], "rows": [0, 1, 7]}]
    with pytest.raises(BlobError, match="outside"):
        decode_raster(bad, parts)


def test_member_of_the_wrong_size_is_refused():
    with pytest.raises(BlobError, match="has 9 bytes"):
        decode_member("sdc_pose.f8", b"\x00" * 9)
    with pytest.raises(BlobError, match="string chunk"):
        decode_member("scenario_id.vlen", b"\x01\x00\x00\x00\xff\xff\xff\x7f")


@pytest.mark.parametrize("path", ["../outside.tar", "/etc/passwd", "shards/../../x", "shards\\x.tar", ""])
def test_manifest_paths_never_leave_the_dataset(dataset_dir, path):
    rows = read_manifest(dataset_dir).to_pylist()
    rows[0]["member_files"] = [path] * len(rows[0]["member_files"])
    write_manifest(dataset_dir, rows)
    with pytest.raises(ShardError, match="leaves the dataset directory|not a relative path"):
        open_dataset(dataset_dir)
    assert not validate_dataset(dataset_dir).ok


def test_symlinks_out_of_the_dataset_are_refused(dataset_dir, tmp_path, fmt):
    rows = read_manifest(dataset_dir).to_pylist()
    target = dataset_dir / rows[0]["member_files"][2]
    outside = tmp_path / "outside.bin"
    outside.write_bytes(target.read_bytes())
    target.unlink()
    os.symlink(outside, target)
    with pytest.raises(ShardError, match="outside the dataset directory"):
        open_dataset(dataset_dir)
    report = validate_dataset(dataset_dir)
    assert not report.ok and any("symlink" in f.reason or "outside" in f.reason for f in report.faults), (
        report.summary()
    )


@pytest.mark.parametrize("name", ["manifest.parquet", "metadata.json", "checksums.json", "zarr.json"])
def test_a_flipped_byte_in_any_directory_file_is_reported(dataset_dir, name, fmt):
    path = dataset_dir / name
    if not path.exists():
        pytest.skip(f"a {fmt} dataset has no {name}")
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x04
    path.write_bytes(bytes(raw))
    report = validate_dataset(dataset_dir)
    assert not report.ok, name
    assert any(name in f.reason or "manifest" in f.reason for f in report.faults), report.summary()


def test_an_extra_file_anywhere_is_reported(dataset_dir):
    (dataset_dir / "notes.txt").write_text("hi")
    (dataset_dir / "shards" / "stray.bin").write_bytes(b"x")
    reasons = [f.reason + str(f.shard) for f in validate_dataset(dataset_dir).faults]
    assert any("notes.txt" in r for r in reasons) and any("stray.bin" in r for r in reasons), reasons


def test_checksums_json_names_every_file(dataset_dir):
    doc = json.loads((dataset_dir / "checksums.json").read_text())
    names = {f[0] for f in doc["files"]}
    assert {"manifest.parquet", "metadata.json"} <= names and not any(n.startswith("shards/") for n in names)
