"""README's "Data in a bucket" commands, run as written (scaled down as the docs' test scales its commands) against
the loopback S3 server: Waymo's bucket stands in as a prefix holding small synthetic files of the same names, and
my-bucket as the test's bucket. Its hope-train line runs in tests/hope_model/test_train_from_bucket.py (which
compares the losses with training from disk); the hope-predict line runs here on a tiny untrained checkpoint of the
same model in its place, and the evaluate line scores what it wrote to the bucket."""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests" / "docs"))
from _blocks import commands, read_blocks, scale_down  # noqa: E402

WAYMO = "gs://waymo_open_dataset_motion_v_1_1_0/uncompressed/scenario/"


def readme_bucket_commands() -> list[str]:
    text = (ROOT / "README.md").read_text().splitlines()
    start = text.index("## Data in a bucket") + 1
    block = next(b for b in read_blocks(ROOT / "README.md") if b.line > start)
    assert "no-run" in block.flags and block.lang == "console"
    return [c.text for c in commands(block)]


def test_the_readme_bucket_commands_run_against_a_loopback_server(s3, tmp_path):
    from occflow_data.synth import generate_scenario, write_scenario_tfrecord

    waymo = s3.url("waymo/")
    for i in range(2):
        f = tmp_path / f"training.tfrecord-0000{i}-of-00002"
        write_scenario_tfrecord(f, [generate_scenario(0, 2 * i + j) for j in range(2)])
        s3.upload(f, f"waymo/training/{f.name}")
    f = tmp_path / "validation.tfrecord-00000-of-00001"
    write_scenario_tfrecord(f, [generate_scenario(1, j) for j in range(2)])
    s3.upload(f, f"waymo/validation/{f.name}")

    cmds = readme_bucket_commands()
    assert [c.split()[:2] for c in cmds] == [["occflow-data", "rasterize"]] * 2 + [
        ["occflow-data", "validate"], ["occflow-data", "inspect"], ["hope-train", "--shards"],
        ["hope-predict", "--checkpoint"], ["occflow-data", "evaluate"]]
    bindir = Path(sys.executable).parent
    for cmd in cmds:
        line = scale_down(cmd).replace(WAYMO, waymo).replace("s3://my-bucket/", s3.url(""))
        argv = shlex.split(line)
        if argv[0] == "hope-train":  # tests/hope_model/test_train_from_bucket.py runs it (and checks its losses)
            assert argv[1:3] == ["--shards", s3.url("womd/train")] and "--preset" in argv
            _tiny_checkpoint(tmp_path / "runs" / "bucket" / "last.pt", argv)  # what it writes, untrained
            continue
        proc = subprocess.run([str(bindir / argv[0]), *argv[1:]], env=s3.env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, f"{line}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        if argv[1] == "validate":
            assert "2 samples in 1 shards, 2 checked, 0 faults" in proc.stdout
        if argv[0] == "hope-predict":
            assert f"2 scenarios in 1 files (occupancy_flow_submission.binproto-00000-of-00001) in " \
                   f"{s3.url('submissions/val_run1')}" in proc.stdout, proc.stdout
            assert {"submissions/val_run1/occupancy_flow_submission.binproto-00000-of-00001",
                    "submissions/val_run1/submission.tar.gz"} <= set(s3.keys())
        if argv[1] == "evaluate":
            assert "scored scenarios: 2" in proc.stdout, proc.stdout
    assert "womd/train/metadata.json" in s3.keys() and "womd/val/metadata.json" in s3.keys()


def _tiny_checkpoint(path: Path, train_argv: list[str]) -> None:
    """A checkpoint of the model the (scaled-down) hope-train line builds, with its initial weights."""
    import torch

    from hope_model import create_model
    from hope_model.checkpoint import save_checkpoint

    torch.manual_seed(0)
    args = dict(variant="swin", preset=train_argv[train_argv.index("--preset") + 1], grid="challenge")
    path.parent.mkdir(parents=True)
    save_checkpoint(path, {"model": create_model(**args).state_dict(), "model_args": args})
