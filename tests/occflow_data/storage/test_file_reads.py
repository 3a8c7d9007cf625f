"""read_window: the bytes of a window of a shard file, or a ShardError naming the file and where in it."""

from __future__ import annotations

import os

import pytest

from occflow_data.errors import ShardError
from occflow_data.dataset import open_dataset
from occflow_data.storage.file_reads import read_window


@pytest.fixture
def file_of_1024(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(bytes(range(256)) * 4)
    return path


def test_a_window_is_its_bytes_and_leaves_the_file_position(file_of_1024):
    with open(file_of_1024, "rb") as f:
        f.seek(7)
        assert read_window(f.fileno(), file_of_1024, 300, 5) == bytes([44, 45, 46, 47, 48])
        assert read_window(f.fileno(), file_of_1024, 1020, 4) == bytes([252, 253, 254, 255])
        assert read_window(f.fileno(), file_of_1024, 1024, 0) == b""
        assert f.tell() == 7 and f.read(1) == b"\x07"


def test_a_window_past_the_end_is_a_short_read_naming_file_and_offset(file_of_1024):
    with open(file_of_1024, "rb") as f, pytest.raises(ShardError, match="short read: 4 of 10 bytes") as e:
        read_window(f.fileno(), file_of_1024, 1020, 10)
    assert e.value.path == str(file_of_1024) and e.value.offset == 1020
    assert str(e.value) == f"{file_of_1024}, byte offset 1020: short read: 4 of 10 bytes"


@pytest.mark.parametrize("offset, size, error", [(8, 4, "IsADirectoryError"), (-1, 4, "OSError"),
                                                 (1 << 70, 4, "OverflowError")])
def test_a_failed_read_names_the_file_and_the_window(tmp_path, file_of_1024, offset, size, error):
    target = tmp_path if error == "IsADirectoryError" else file_of_1024  # pread of a directory fails (EISDIR)
    fd = os.open(target, os.O_RDONLY)
    try:
        with pytest.raises(ShardError, match=rf"cannot read bytes \[{offset}, {offset + size}\): {error}") as e:
            read_window(fd, target, offset, size)
    finally:
        os.close(fd)
    assert e.value.path == str(target)


def test_a_truncated_shard_file_is_a_short_read_of_the_member_it_cuts(dataset_dir):
    ds = open_dataset(dataset_dir)
    row = ds.manifest.to_pylist()[1]  # shard t-0, sample 1
    m = row["member_names"].index("input_2d.ofb")
    target, offset, size = dataset_dir / row["member_files"][m], row["member_offsets"][m], row["member_sizes"][m]
    os.truncate(target, offset + size - 1)
    assert ds[0]["scenario_id"] == ds.manifest["scenario_id"][0].as_py()  # what lies before the cut still reads
    with pytest.raises(ShardError, match=f"short read: {size - 1} of {size} bytes") as e:
        ds[1]
    assert e.value.path == str(target) and e.value.offset == offset
