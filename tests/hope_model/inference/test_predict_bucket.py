"""hope-predict --shards s3://… --out s3://… (the loopback S3 server): the files and the upload archive a local run
of the same checkpoint on the local copy writes, byte for byte; an earlier run's files replaced, a user's objects
left alone; a missing bucket or dataset prefix, or a URL with a secret, one error line naming the (redacted) URL."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from hope_model import create_model
from hope_model.checkpoint import save_checkpoint
from hope_model.cli import predict_main
from occflow_testing import train_data
from occflow_testing.object_store import DUMMY_SECRET

SUB = "occupancy_flow_submission.binproto"


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """A dataset of 3 samples in 2 shards, a tiny checkpoint, and the local run's output directory."""
    root = tmp_path_factory.mktemp("predict_bucket")
    shards = train_data.write_dataset(root / "ds", train_data.rasterized_samples(3, seed=5), "webdataset",
                                      per_shard=2)
    torch.manual_seed(0)
    args = dict(variant="swin", preset="tiny", grid="challenge")
    ckpt = save_checkpoint(root / "swin.pt", {"model": create_model(**args).state_dict(), "model_args": args})
    res = _predict(ckpt, str(shards), str(root / "sub"))
    assert res.exit_code == 0, res.output
    return Path(shards), ckpt, root / "sub"


def _predict(ckpt: Path, shards: str, out: str, *more: str):
    return CliRunner().invoke(predict_main, ["--checkpoint", str(ckpt), "--shards", shards, "--out", out,
                                             "--device", "cpu", "--quiet", *more])


def _upload_dir(s3, root: Path, prefix: str) -> None:
    for p in sorted(root.rglob("*")):
        if p.is_file():
            s3.upload(p, f"{prefix}/{p.relative_to(root).as_posix()}")


def test_bucket_to_bucket_writes_the_bytes_of_a_local_run(s3, local_run):
    shards, ckpt, local_out = local_run
    _upload_dir(s3, shards, "ds")
    s3.put(f"sub/{SUB}-00000-of-00005", b"an earlier run")  # replaced: a name hope-predict writes
    s3.put(f"sub/{SUB}-00000-of-00002.bak", b"the user's backup")  # left alone, like any other object
    s3.put("sub/notes.txt", b"the user's notes")
    s3.put(f"sub/deeper/{SUB}-00000-of-00005", b"not directly under --out")

    res = _predict(ckpt, s3.url("ds"), s3.url("sub"))
    assert res.exit_code == 0, res.output
    names = [f"{SUB}-00000-of-00002", f"{SUB}-00001-of-00002", "submission.tar.gz"]
    assert sorted(p.name for p in local_out.iterdir()) == names
    assert sorted(k for k in s3.keys() if k.startswith("sub/")) == sorted(
        [f"sub/{n}" for n in names] + [f"sub/{SUB}-00000-of-00002.bak", "sub/notes.txt",
                                       f"sub/deeper/{SUB}-00000-of-00005"])
    for n in names:  # the archive too: fixed names, modes and times
        assert s3.get(f"sub/{n}") == (local_out / n).read_bytes(), n
    assert s3.get("sub/notes.txt") == b"the user's notes"
    assert s3.get(f"sub/{SUB}-00000-of-00002.bak") == b"the user's backup"
    out = res.output
    assert f"upload archive: {s3.url('sub/submission.tar.gz')} " in out and f") in {s3.url('sub')}" in out
    assert f"3 scenarios in 2 files ({SUB}-00000-of-00002 ... {SUB}-00001-of-00002)" in out
    assert f"replaced 1 submission file(s) of an earlier run: {SUB}-00000-of-00005" in out
    assert f"left alone 1 file(s) not written by hope-predict: {SUB}-00000-of-00002.bak" in out
    assert DUMMY_SECRET not in out

    again = _predict(ckpt, s3.url("ds"), s3.url("sub") + "/")  # a second run (prefix with a slash): same objects
    assert again.exit_code == 0, again.output
    assert "replaced" not in again.output
    assert s3.get(f"sub/{SUB}-00001-of-00002") == (local_out / f"{SUB}-00001-of-00002").read_bytes()


def test_a_local_out_with_the_archive_in_a_bucket(s3, local_run, tmp_path):
    shards, ckpt, local_out = local_run
    res = _predict(ckpt, str(shards), str(tmp_path / "sub"), "--archive", s3.url("upload/sub.tar.gz"))
    assert res.exit_code == 0, res.output
    assert s3.get("upload/sub.tar.gz") == (local_out / "submission.tar.gz").read_bytes()
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == [f"{SUB}-00000-of-00002", f"{SUB}-00001-of-00002"]
    assert f"upload archive: {s3.url('upload/sub.tar.gz')} " in res.output


def test_a_missing_bucket_or_dataset_prefix_is_one_line_naming_the_url(s3, local_run, tmp_path):
    shards, ckpt, _ = local_run
    missing_bucket = "s3://occflow-test-no-such-bucket/sub"
    res = _predict(ckpt, str(shards), missing_bucket)
    assert res.exit_code == 3, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and "occflow-test-no-such-bucket" in lines[0], lines
    assert "no such bucket" in lines[0]

    res = _predict(ckpt, s3.url("no/such/ds"), str(tmp_path / "sub"))
    assert res.exit_code == 1, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and s3.url("no/such/ds") in lines[0] and "metadata.json" in lines[0], lines
    assert not (tmp_path / "sub").exists()

    res = _predict(ckpt, "s3://occflow-test-no-such-bucket/ds", str(tmp_path / "sub"))  # as a missing directory
    assert res.exit_code == 1, res.output
    assert len(res.output.strip().splitlines()) == 1 and "occflow-test-no-such-bucket" in res.output

    signed = s3.url("sub") + "?X-Amz-Signature=s3cr3tsignature"  # refused before anything is read or written
    res = _predict(ckpt, str(shards), str(tmp_path / "sub"), "--archive", signed)
    assert res.exit_code == 1, res.output
    assert "s3cr3tsignature" not in res.output and "X-Amz-Signature=***" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1 and not (tmp_path / "sub").exists()
