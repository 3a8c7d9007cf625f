"""The leaderboard's own data through the rasterize job: test-split files (cut from the real records, both
formats) give an input-only dataset every reader handles; a mix of kinds is refused; training_20s-length scenes
become windows only when asked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.readers import iter_records
from occflow_data.readers.scenario_proto import scenario_to_proto
from occflow_data.readers.tfrecord import TFRecordWriter
from occflow_data.dataset import open_dataset, read_dataset_metadata, read_manifest, validate_dataset
from occflow_data.synth import (
    generate_long_scenario, write_test_split_tfrecord,
)
from occflow_data.jobs import JobConfigError, RasterizeJobConfig, rasterize_dataset

INPUT_KEYS = ["input_2d", "input_3d_coords", "input_3d_feats", "scenario_id", "sdc_pose"]


def run(inputs, out: Path, **kw):
    return rasterize_dataset(RasterizeJobConfig(inputs=tuple(str(p) for p in inputs), out=str(out), progress=False,
                                                **kw))


@pytest.fixture(scope="module")
def testing_files(scenario_file, example_file, tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("testing")
    a, b = d / "testing.tfrecord-00000-of-00150", d / "testing_tfexample.tfrecord-00000-of-00150"
    assert write_test_split_tfrecord(scenario_file, a) == 1 and write_test_split_tfrecord(example_file, b) == 1
    return a, b


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_test_split_files_give_an_input_only_dataset(testing_files, scenario_file, example_file, tmp_path, fmt):
    out, full = tmp_path / "test_ds", tmp_path / "full_ds"
    res = run(testing_files, out, format=fmt, grid="challenge")
    assert (res.num_samples, res.num_rejects) == (2, 0)
    run([scenario_file, example_file], full, format=fmt, grid="challenge")
    meta = read_dataset_metadata(out)
    assert meta["has_ground_truth"] is False and read_dataset_metadata(full)["has_ground_truth"] is True
    assert not any(k.startswith("gt_") for k in meta["keys"])
    assert read_manifest(out).column("has_ground_truth").to_pylist() == [False, False]
    assert read_manifest(full).column("has_ground_truth").to_pylist() == [True, True]
    ds, ref = open_dataset(out), open_dataset(full)
    small = ["scenario_id.vlen", "sdc_pose.f8"] if fmt == "zarr" else ["scenario_id.json", "sdc_pose.npy"]
    assert sorted(ds.member_names) == ["input_2d.ofb", "input_3d.ofb", *small]  # no gt_* member
    by_id = {s["scenario_id"]: s for s in ref}
    for sample in ds:
        assert sorted(sample) == INPUT_KEYS
        want = by_id[sample["scenario_id"]]
        for k in INPUT_KEYS[:3] + ["sdc_pose"]:
            assert sample[k].tobytes() == want[k].tobytes(), k  # the inputs of the full records, bit for bit
    report = validate_dataset(out)
    assert report.ok and report.samples_checked == 2 and report.has_ground_truth is False, report.summary()
    assert "(inputs only: no ground truth)" in report.summary()

    res = CliRunner().invoke(cli, ["inspect", "shard", str(out), "--render", str(tmp_path / "s.png")])
    assert res.exit_code == 0, res.output
    assert "ground truth: none (test split: inputs only)" in res.output and (tmp_path / "s.png").stat().st_size > 0
    shard = out / ds.shards[0]
    res = CliRunner().invoke(cli, ["inspect", "shard", str(shard)])
    assert res.exit_code == 0 and "ground truth: none (inputs only)" in res.output
    res = CliRunner().invoke(cli, ["validate", str(out), "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["has_ground_truth"] is False


def test_torch_adapters_read_an_input_only_dataset(testing_files, tmp_path):
    import torch

    from occflow_data.torch_adapters import ShardBatchStream, ShardDataset, collate_samples, read_batch, to_device

    out = tmp_path / "test_ds"
    run(testing_files, out, format="zarr", grid="challenge")
    ds = ShardDataset(out)
    batch = collate_samples([ds[0], ds[1]])
    assert sorted(batch) == INPUT_KEYS and batch["input_2d"].shape == (2, 98, 256, 256)
    assert batch["input_3d_coords"][:, 0].unique().tolist() == [0, 1]
    packed = read_batch(open_dataset(out), [0, 1], packed=True)
    dense = to_device(packed, "cpu")
    assert torch.equal(dense["input_2d"], batch["input_2d"]) and torch.equal(dense["input_3d_feats"],
                                                                            batch["input_3d_feats"])
    stream = ShardBatchStream(out, batch_size=2, shuffle=False, packed=True)
    (b,) = list(stream)
    assert sorted(k for k in b if not k.startswith("_")) == ["input_2d", "input_3d", "scenario_id", "sdc_pose"]


def test_evaluate_and_hope_train_refuse_a_dataset_without_ground_truth(testing_files, tmp_path):
    from hope_model.cli import train_main

    out = tmp_path / "test_ds"
    run(testing_files, out, format="webdataset", grid="challenge")
    sub = tmp_path / "sub.binproto"
    sub.write_bytes(b"")
    res = CliRunner().invoke(cli, ["evaluate", "--shards", str(out), "--predictions", str(sub)])
    assert res.exit_code == 1
    (line,) = res.output.strip().splitlines()
    assert line == (f"Error: {out / 'metadata.json'}: this dataset has no ground truth (rasterized from test-split "
                    "records, which have no future); occflow-data evaluate needs a dataset rasterized from training "
                    "or validation records")
    run_dir = tmp_path / "run"
    res = CliRunner().invoke(train_main, ["--shards", str(out), "--max-steps", "1", "--out", str(run_dir), "-q"])
    assert res.exit_code == 1
    (line,) = res.output.strip().splitlines()
    assert "this dataset has no ground truth" in line and "hope-train needs a dataset rasterized" in line
    assert not run_dir.exists()  # nothing started


def test_inputs_mixing_kinds_are_refused_before_anything_is_written(testing_files, scenario_file, tmp_path):
    out = tmp_path / "mixed"
    with pytest.raises(JobConfigError, match=r"the inputs mix files with a future \(1: motion_data_one_scenario"
                       r"\.tfrecord\) and test-split files without one \(2: testing\.tfrecord-00000-of-00150, "
                       r"testing_tfexample\.tfrecord-00000-of-00150\); .* separate --out directories"):
        run([scenario_file, *testing_files], out)
    assert sorted(p.name for p in out.iterdir()) == []  # not even the lock: it goes when the job ends


def test_a_record_of_the_other_kind_inside_a_file_is_rejected(scenario_file, tmp_path):
    from occflow_data.synth import scenario_record_to_test_split

    full = next(iter_records(scenario_file)).data
    path = tmp_path / "odd.tfrecord"
    with TFRecordWriter(path) as w:
        w.write(full)
        w.write(scenario_record_to_test_split(full))
    res = run([path], tmp_path / "ds", grid="challenge")
    assert (res.num_samples, res.num_rejects) == (1, 1)
    (rej,) = [json.loads(line) for line in (tmp_path / "ds" / "rejects.jsonl").read_text().splitlines()]
    assert (rej["record"], rej["error"]) == (1, "ScenarioValidationError")
    assert rej["reason"] == ("scenario '637f20cafde22ff8' has no future (test-split layout), but this dataset holds "
                             "ground truth: a dataset holds one kind; rasterize test-split files into their own --out")
    assert read_dataset_metadata(tmp_path / "ds")["has_ground_truth"] is True


@pytest.fixture(scope="module")
def long_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("t20") / "training_20s.tfrecord-00000-of-01000"
    with TFRecordWriter(path) as w:
        for i in range(2):
            w.write(scenario_to_proto(generate_long_scenario(seed=5, index=i)).SerializeToString())
    return path


def test_long_scenes_are_rejected_without_the_window_option(long_file, tmp_path):
    from occflow_data.jobs import EmptyDatasetError

    with pytest.raises(EmptyDatasetError, match="gave 2 rejected record"):  # nothing else to rasterize: no dataset
        run([long_file], tmp_path / "ds", grid="challenge")
    rejects = [json.loads(line) for line in (tmp_path / "ds" / "rejects.jsonl").read_text().splitlines()]
    assert all("got 201 steps with current index 10" in r["reason"] and "--window-stride N" in r["reason"]
               for r in rejects)


def test_long_scenes_as_windows(long_file, tmp_path):
    from occflow_data.raster.sample import rasterize_sample
    from occflow_data.readers import read_scenarios
    from occflow_data.scenario.steps import windows
    from occflow_data.schema import get_grid

    out = tmp_path / "ds"
    res = CliRunner().invoke(cli, ["rasterize", str(long_file), "--out", str(out), "--grid", "challenge",
                                   "--window-stride", "50", "--quiet"])
    assert res.exit_code == 0, res.output
    scenes = read_scenarios(long_file, validate=False)
    rows = read_manifest(out).to_pylist()
    assert [(r["scenario_id"], r["source_record"], r["window_start"]) for r in rows] == [
        (f"{s.scenario_id}-w{start:03d}", k, start) for k, s in enumerate(scenes) for start in (0, 50, 100)]
    assert validate_dataset(out).ok and read_dataset_metadata(out)["has_ground_truth"] is True
    ds = open_dataset(out)
    start, window = windows(scenes[1], 50)[2]
    want = rasterize_sample(window, get_grid("challenge"))
    got = ds[5]
    assert sorted(got) == sorted(want) and all(np.array_equal(got[k], want[k]) for k in want if k != "scenario_id")
    assert json.loads((out / "resolved_config.json").read_text())["config"]["window_stride"] == 50
    # A rerun with another stride would write other samples: refused like any other change of output settings.
    with pytest.raises(JobConfigError, match="window_stride: 50 there, 91 now"):
        run([long_file], out, grid="challenge", window_stride=91)
