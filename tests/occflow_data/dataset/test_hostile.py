"""Hostile shards: sizes checked before allocating, no inflation beyond them, paths confined to the dataset."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from occflow_data.errors import ShardError
from occflow_data.dataset import open_dataset, read_manifest, validate_dataset, write_manifest
from occflow_data.format.blob import BlobError, compress, decompress, frame_content_size, pack_blob, unpack_blob
from occflow_data.format.arrays import decode_raster, encode_raster
from occflow_data.format.members import decode_member
from occflow_data.format.read_plan import ReadPlan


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


# -- issue 27: every decoder bounded by what it declares ---------------------------------------------------------


def _peak_and_cpu(fn):
    """(result or exception, peak traced bytes, CPU seconds) of fn()."""
    import time
    import tracemalloc

    tracemalloc.start()
    t0 = time.process_time()
    try:
        got = fn()
    except Exception as e:  # returned, asserted on by the caller
        got = e
    cpu = time.process_time() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return got, peak, cpu


def _every_door(name: str, blob: bytes, zarr_shape=None, zarr_dtype=np.float32):
    from occflow_data.storage import occflow_decoder
    from occflow_data.format.zarr_codec import decode_chunk

    from occflow_testing.fuzz import EXACT

    doors = {"handler": lambda: occflow_decoder("." + name, blob),
             "dense": lambda: decode_member(name, blob, ReadPlan(expect=EXACT)),
             "packed": lambda: decode_member(name, blob, ReadPlan(packed=True, expect=EXACT))}
    if zarr_shape is not None:
        doors["zarr"] = lambda: decode_chunk(blob, zarr_shape, np.dtype(zarr_dtype))
    return {door: _peak_and_cpu(fn) for door, fn in doors.items()}


def test_a_group_that_repeats_a_row_is_refused_before_any_store():
    from occflow_testing.hostile import repeated_rows_blob

    blob = repeated_rows_blob(repeats=100_000)  # 400 KB: unchecked, 100,000 stores of a whole plane
    for door, (got, peak, cpu) in _every_door("input_2d.ofb", blob, (1, 98, 256, 256)).items():
        assert isinstance(got, BlobError) and "list a channel twice" in str(got), (door, got)
        assert peak < 32 << 20 and cpu < 2, (door, peak, cpu)


def test_the_planes_of_a_mask_must_be_distinct():
    from occflow_testing.hostile import repeated_planes_blob

    for door, (got, peak, _) in _every_door("input_2d.ofb", repeated_planes_blob(), (1, 98, 256, 256)).items():
        assert isinstance(got, BlobError) and "repeat" in str(got), (door, got)
        assert peak < 64 << 20, (door, peak)  # (the dense doors hold their 25.7 MB output)


def test_channel_lists_are_checked_in_linear_time():
    """120,000 one-row groups of a 120,000-channel raster: a quadratic scan of the rows took hours."""
    from occflow_data.format.zarr_codec import decode_chunk

    from occflow_testing.hostile import row_scan_blob

    blob = row_scan_blob(25_000)  # ~0.8 MB: the 1 MiB header limit
    got, peak, cpu = _peak_and_cpu(lambda: decode_chunk(blob, (1, 25_000, 1), np.dtype(np.float32)))
    assert isinstance(got, np.ndarray) and got.shape == (1, 25_000, 1) and not got.any()
    assert cpu < 5, cpu  # (~0.1 s without tracing; unchecked it was minutes)


def test_a_wide_raster_without_groups_builds_no_python_lists():
    from occflow_data.format.zarr_codec import decode_chunk

    from occflow_testing.hostile import wide_channel_blob

    blob = wide_channel_blob(1 << 27)  # 101 bytes declaring 2**27 channels
    doors = _every_door("extra.ofb", blob)
    assert all(isinstance(g, BlobError) and "bigger than" in str(g) for g, _, _ in doors.values()), doors
    # what a zarr array of that shape declares is what zarr allocates: the decoder adds no list of 2**27 ints
    got, peak, _ = _peak_and_cpu(lambda: decode_chunk(blob, (1, 1 << 27, 1), np.dtype(np.float32)))
    assert isinstance(got, np.ndarray) and got.shape == (1, 1 << 27, 1)
    # beyond the 512 MB output itself (np.zeros: calloc'd, untouched pages), no more than 16 MB of anything
    assert peak - got.nbytes < 16 << 20, peak


def test_a_voxel_chunk_decodes_in_bounded_windows():
    """A 4 KB voxel chunk of a 4 x 4096 x 4096 grid, every agent bit set: its 64 MB of codes, the 24 MB its
    planes inflate to and one window of temporaries (unchecked: int64 lists of every pixel, ~10 x the output)."""
    from occflow_data.format.zarr_codec import decode_chunk

    from occflow_testing.hostile import voxel_bomb_blob

    blob = voxel_bomb_blob(4, 4096)
    assert len(blob) < 4096
    doors = _every_door("input_3d.ofb", blob)
    assert all(isinstance(g, BlobError) and "voxel grid" in str(g) for g, _, _ in doors.values()), doors
    got, peak, _ = _peak_and_cpu(lambda: decode_chunk(blob, (1, 4, 4096, 4096), np.dtype(np.uint8)))
    assert isinstance(got, np.ndarray) and got.shape == (1, 4, 4096, 4096) and int(got.min()) == 7
    assert peak < 2.5 * (64 << 20), peak >> 20


@pytest.mark.parametrize("header, reason", [
    ({"kind": "raw", "dtype": None, "shape": [4]}, "dtype"),
    ({"kind": "raw", "dtype": "|O", "shape": [4]}, "dtype"),
    ({"kind": "raw", "dtype": "(2,)<f4", "shape": [4]}, "dtype"),
    ({"kind": "raw", "dtype": [["a", "<f4"]], "shape": [4]}, "dtype"),
    ({"kind": "raw", "dtype": "<f4", "shape": [1] * 70}, "shape"),
    ({"kind": "raw", "dtype": "<f4", "shape": [True, 2]}, "shape"),
    ({"kind": "raster", "dtype": "<f4", "shape": [2, 2], "channel_axis": 0.0, "groups": []}, "channel axis"),
    ({"kind": "raster", "dtype": "<f4", "shape": [2, 2], "channel_axis": 0, "groups": [{"rows": [0]}]}, "codec"),
    ({"kind": "raster", "dtype": "<f4", "shape": [2, 2], "channel_axis": 0, "groups": {"rows": [0]}}, "list"),
    ({"kind": "raster", "dtype": "<f4", "shape": [2, 2], "channel_axis": 0,
      "groups": [{"rows": [0], "codec": "bits", "part": 0, "planes": [0], "nplanes": True}]}, "count"),
    ({"kind": "voxel_table", "coords": ["<i4", [2, 3]], "feats": ["<f4", [3, 6]]}, "coords and"),
    ({"kind": 7}, "kind"),
])
def test_header_values_of_the_wrong_type_are_blob_errors(header, reason):
    blob = pack_blob(header, [compress(np.zeros(64, np.uint8))])
    with pytest.raises(BlobError, match=reason) as e:
        decode_member("extra.ofb" if header.get("kind") != "voxel_table" else "input_3d.ofb", blob)
    assert e.value.__cause__ is None  # refused by a check, not caught after the fact


def test_a_blob_of_another_kind_or_dtype_than_its_key_is_refused():
    from occflow_data.format.arrays import encode_raster, encode_raw

    with pytest.raises(BlobError, match="cannot be a 'raw' blob"):
        decode_member("input_2d.ofb", encode_raw(np.zeros((98, 4, 4), np.float32)))
    with pytest.raises(BlobError, match="not float32"):
        decode_member("gt_vehicles_flow.ofb", encode_raster(np.zeros((8, 256, 256, 2), np.int32), channel_axis=-1))
    with pytest.raises(BlobError, match="expected \\[98, 1..768, 1..768\\]"):
        decode_member("input_2d.ofb", encode_raster(np.zeros((5, 4, 4), np.float32), channel_axis=0))


def test_small_members_are_checked_before_they_are_read():
    import io as _io

    buf = _io.BytesIO()
    np.save(buf, np.zeros(4))
    good = buf.getvalue()
    assert decode_member("sdc_pose.npy", good)["sdc_pose"].tolist() == [0.0] * 4
    huge = good.replace(b"(4,)", b"(1000000000000,)")  # declares 8 TB, holds 32 bytes
    with pytest.raises(BlobError, match="data bytes, its header declares"):
        decode_member("weights.npy", huge[:10] + huge[10:])
    with pytest.raises(BlobError, match="expected float64 \\[4\\]"):
        decode_member("sdc_pose.npy", huge)
    with pytest.raises(BlobError, match="not JSON"):
        decode_member("notes.json", b"[" * 100_000)
    with pytest.raises(BlobError, match="not a string"):
        decode_member("scenario_id.json", b"[1]")
    with pytest.raises(BlobError, match="more than the"):
        decode_member("notes.json", b" " * (2 << 20))
    with pytest.raises(BlobError, match="not UTF-8"):
        decode_member("scenario_id.vlen", b"\x01\x00\x00\x00\x02\x00\x00\x00\xff\xfe")


def test_a_manifest_window_beyond_its_file_is_refused_before_reading(dataset_dir):
    rows = read_manifest(dataset_dir).to_pylist()
    rows[0]["member_sizes"] = [1 << 40] * len(rows[0]["member_sizes"])  # a terabyte "member"
    write_manifest(dataset_dir, rows)
    with pytest.raises(ShardError, match="short read"):
        open_dataset(dataset_dir)[0]
