"""occflow-data rasterize: flags, the JSON config file, errors and exit codes (the library: tests/occflow_data/jobs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_help_lists_every_option_and_examples():
    res = invoke("rasterize", "--help")
    assert res.exit_code == 0
    for opt in ("--out", "--format", "--grid", "--workers", "--executor", "--address", "--strict",
                "--samples-per-shard", "--config", "--gt-classes", "--quiet", "Examples:"):
        assert opt in res.output, opt


def test_rasterize_then_rerun(synth_tfrecord: Path, tmp_path: Path):
    out = tmp_path / "ds"
    args = ("rasterize", str(synth_tfrecord), "--out", str(out), "--format", "webdataset", "--grid", "challenge",
            "--samples-per-shard", "3")
    res = invoke(*args)
    assert res.exit_code == 0, res.output
    assert "4 samples in 2 shards, 0 rejected; 1 files rasterized, 0 already done" in res.output
    res = invoke(*args)
    assert res.exit_code == 0 and "0 files rasterized, 1 already done; 0 scenes" in res.output
    assert invoke("-q", *args).output == ""


def test_config_file_with_flags_overriding_it(synth_tfrecord: Path, tmp_path: Path):
    out = tmp_path / "ds"
    job = tmp_path / "job.json"
    job.write_text(json.dumps({"inputs": [str(synth_tfrecord)], "out": str(out), "format": "webdataset",
                               "grid": "paper", "samples_per_shard": 1, "raster": {"line_width_m": 0.4}}))
    res = invoke("rasterize", "--config", str(job), "--grid", "challenge", "--gt-classes", "vehicles,pedestrians",
                 "--quiet")
    assert res.exit_code == 0, res.output
    resolved = json.loads((out / "resolved_config.json").read_text())["config"]
    assert (resolved["format"], resolved["grid"], resolved["samples_per_shard"]) == ("webdataset", "challenge", 1)
    assert resolved["raster"]["line_width_m"] == 0.4
    assert resolved["raster"]["gt_classes"] == ["vehicles", "pedestrians"]
    assert resolved["progress"] is False
    from occflow_data.dataset import open_dataset

    sample = open_dataset(out)[0]
    assert sample["input_2d"].shape == (98, 256, 256)
    assert sample["gt_pedestrians_observed_occupancy"].shape == (8, 256, 256)
    assert len(list((out / "shards").iterdir())) == 4


def test_another_grid_into_the_same_dir_fails(synth_tfrecord: Path, tmp_path: Path):
    out = tmp_path / "ds"
    assert invoke("-q", "rasterize", str(synth_tfrecord), "--out", str(out), "--grid", "challenge").exit_code == 0
    res = invoke("rasterize", str(synth_tfrecord), "--out", str(out), "--grid", "paper")
    assert res.exit_code == 1
    assert "was rasterized with other settings (grid: 'challenge' there, 'paper' now)" in res.output


def test_strict_exits_non_zero_naming_file_and_record(synth_tfrecord: Path, tmp_path: Path):
    from occflow_data.readers.tfrecord import iter_records

    bad = tmp_path / "bad.tfrecord"
    raw = bytearray(synth_tfrecord.read_bytes())
    second = list(iter_records(synth_tfrecord))[1]
    raw[second.offset + 20] ^= 0xFF
    bad.write_bytes(bytes(raw))
    res = invoke("rasterize", str(bad), "--out", str(tmp_path / "ds"), "--grid", "challenge", "--strict")
    assert res.exit_code == 1
    assert f"{bad.resolve()}, record 1, byte offset {second.offset}: data checksum mismatch" in res.output
    res = invoke("rasterize", str(bad), "--out", str(tmp_path / "ds"), "--grid", "challenge")
    assert res.exit_code == 0 and "3 samples in 1 shards, 1 rejected" in res.output


@pytest.mark.parametrize(
    "args, code, message",
    [
        (("rasterize", "--out", "x"), 2, "give INPUT files"),
        (("rasterize", "a.tfrecord"), 2, "give --out DIR"),
        (
            ("rasterize", "does-not-exist.tfrecord", "--out", "x"),
            1,
            "input file does-not-exist.tfrecord does not exist",
        ),
        (("rasterize", "nothing-*.tfrecord", "--out", "x"), 1, "input pattern 'nothing-*.tfrecord' matches no file"),
        (("rasterize", "a", "--out", "x", "--format", "hdf5"), 2, "Invalid value for '--format'"),
        (("rasterize", "a", "--out", "x", "--workers", "0"), 2, "Invalid value for '--workers'"),
        (("rasterize", "a", "--out", "x", "--address", "h:1"), 1, "only used by the ray executor"),
        (("rasterize", "a", "--out", "x", "--gt-classes", "vehicles,trucks"), 1, "unknown ground-truth classes"),
    ],
)
def test_bad_invocations(args, code, message, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, list(args))
    assert res.exit_code == code, res.output
    assert message in res.output
    assert not (tmp_path / "x").exists()
