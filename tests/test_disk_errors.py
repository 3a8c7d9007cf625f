"""A full disk (a file-size limit: writes fail with EFBIG, as on ENOSPC) and a read-only one, met by the real
commands in real processes: one error line, exit code 3, nothing half-written, and a rerun on a good disk completes."""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from occflow_data.dataset import validate_dataset

CLI = [sys.executable, "-c", "from occflow_data.cli.main import cli; cli()"]


def _limit_file_size(limit: int):
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # Python ignores SIGXFSZ: writes fail instead
    return set_limit


def run_cli(*args: str, file_size_limit: int | None = None, wrap: list[str] | None = None):
    argv = [*(wrap or []), *CLI, *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=300,
                          preexec_fn=None if file_size_limit is None else _limit_file_size(file_size_limit))


def assert_one_error(proc: subprocess.CompletedProcess, code: int, fragment: str) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == code, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("Error: ") and fragment in last, last
    assert sum(line.startswith("Error: ") for line in proc.stderr.splitlines()) == 1


def mtimes(d: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(d)): (p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(d.rglob("*"))}


def hidden_files(d: Path) -> list[Path]:
    return [p for p in d.rglob(".*") if p.name != ".rasterize.lock"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("disk_inputs")
    files = [d / "a.tfrecord", d / "b.tfrecord"]
    for i, f in enumerate(files):
        assert run_cli("synth", "--out", str(f), "--scenarios", "2", "--seed", str(i)).returncode == 0
    return files


def _rasterize(files, out: Path, **kw):
    return run_cli("-q", "rasterize", *map(str, files), "--out", str(out), "--format", "webdataset", "--grid",
                   "challenge", "--samples-per-shard", "1", **kw)


def test_a_full_disk_is_one_line_and_leaves_nothing_half_written(inputs, tmp_path: Path):
    out = tmp_path / "ds"
    proc = _rasterize(inputs, out, file_size_limit=16 << 10)  # a shard (~25 kB) is larger
    assert_one_error(proc, 3, "File too large")
    assert not (out / "manifest.parquet").exists() and not (out / "metadata.json").exists()
    assert hidden_files(out) == []  # no temp file stays behind
    proc = _rasterize(inputs, out)  # a good disk again: the run completes
    assert proc.returncode == 0, proc.stderr
    assert validate_dataset(out).ok

    synth = tmp_path / "big.tfrecord"
    proc = run_cli("synth", "--out", str(synth), "--scenarios", "4", file_size_limit=16 << 10)
    assert_one_error(proc, 3, "File too large")
    assert list(tmp_path.glob("*big*")) == [] and list(tmp_path.glob(".*")) == []


def _read_only_wrapper(d: Path) -> list[str] | None:
    """A command prefix that runs with `d` read-only, or None if this machine cannot make it so."""
    if os.geteuid() != 0:
        d.chmod(0o555)
        return []
    if shutil.which("unshare") is None:
        return None
    script = f"mount --bind '{d}' '{d}' && mount -o remount,bind,ro '{d}' && exec \"$@\""
    probe = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", "true"], capture_output=True)
    return ["unshare", "-m", "sh", "-c", script, "sh"] if probe.returncode == 0 else None


def test_a_read_only_disk_is_one_line_and_changes_nothing(inputs, tmp_path: Path):
    out = tmp_path / "ds"
    assert _rasterize(inputs[:1], out).returncode == 0
    before = mtimes(out)
    wrap = _read_only_wrapper(out)
    if wrap is None:
        pytest.skip("cannot make a directory read-only here (root without mount namespaces)")
    try:
        proc = run_cli("-q", "rasterize", *map(str, inputs), "--out", str(out), "--format", "webdataset", "--grid",
                       "challenge", "--samples-per-shard", "1", wrap=wrap)  # a new input: its task must write
        assert_one_error(proc, 3, "Read-only file system" if os.geteuid() == 0 else "Permission denied")
    finally:
        out.chmod(0o755)
    assert mtimes(out) == before  # the dataset is as it was, complete and valid
    assert validate_dataset(out).ok
