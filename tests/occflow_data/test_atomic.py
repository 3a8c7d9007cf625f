"""occflow_data.atomic: the one write policy (temp beside the file, fsync, rename, fsync the directory)."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from occflow_data.atomic import atomic_open, atomic_path, temp_path, with_path, write_bytes_atomic, write_text_atomic


def test_writes_and_replaces_leaving_no_temp(tmp_path: Path):
    p = tmp_path / "a.json"
    assert write_text_atomic(p, "one") == p and p.read_text() == "one"
    write_bytes_atomic(p, b"two")
    assert p.read_bytes() == b"two"
    assert sorted(e.name for e in tmp_path.iterdir()) == ["a.json"]


def test_a_failure_keeps_the_old_file_and_removes_the_temp(tmp_path: Path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="boom"), atomic_open(p) as f:
        f.write(b"half")
        raise RuntimeError("boom")
    assert p.read_bytes() == b"old"
    assert sorted(e.name for e in tmp_path.iterdir()) == ["a.bin"]


def test_atomic_path_names_the_final_file_in_errors(tmp_path: Path):
    p = tmp_path / "x.parquet"
    with pytest.raises(OSError) as info, atomic_path(p):
        raise OSError(errno.ENOSPC, "No space left on device")
    assert info.value.filename == str(p) and info.value.errno == errno.ENOSPC and not p.exists()
    named = OSError(errno.EACCES, "denied", "/else")
    assert with_path(named, p) is named  # an error that names its file is kept as it is


def test_temp_names_are_hidden_beside_the_final_and_unique(tmp_path: Path):
    a, b = temp_path(tmp_path / "m.json"), temp_path(tmp_path / "m.json")
    assert a != b and a.parent == tmp_path and a.name.startswith(".m.json.tmp-")
