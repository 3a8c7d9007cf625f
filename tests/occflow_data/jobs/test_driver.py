"""rasterize_dataset end to end on real parts: WOMD files (synthetic and the real samples) -> shards on disk ->
read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from occflow_data import errors
from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.readers.womd import read_scenarios
from occflow_data.schema import get_grid
from occflow_data.dataset import open_dataset, read_dataset_metadata, read_manifest, validate_dataset
from occflow_data.jobs import JobConfigError, RasterizeJobConfig, rasterize_dataset
from occflow_data.jobs.inputs import task_name


def run(inputs, out: Path, **kw):
    return rasterize_dataset(
        RasterizeJobConfig(inputs=tuple(str(p) for p in inputs), out=str(out), progress=False, **kw)
    )


def assert_valid(out: Path) -> None:
    report = validate_dataset(out)
    assert report.ok, report


def assert_sample_equal(got: dict, want: dict) -> None:
    assert sorted(got) == sorted(want)
    for k, v in want.items():
        if isinstance(v, np.ndarray):
            assert got[k].dtype == v.dtype and np.array_equal(got[k], v), k
        else:
            assert got[k] == v, k


def check_dataset(out: Path, files, grid: str, raster: RasterConfig = RasterConfig(), check_every: int = 1) -> None:
    """The dataset in `out` validates and holds, in order, exactly the samples rasterized directly from `files`."""
    assert_valid(out)
    rows = read_manifest(out).to_pylist()
    scenarios = [(Path(f).resolve(), s) for f in sorted(Path(f).resolve() for f in files) for s in read_scenarios(f)]
    assert [(r["source_file"], r["source_record"]) for r in rows] == [(str(f), s.source.record) for f, s in scenarios]
    assert [r["scenario_id"] for r in rows] == [s.scenario_id for _, s in scenarios]
    assert [r["source_offset"] for r in rows] == [s.source.offset for _, s in scenarios]
    ds = open_dataset(out)
    assert len(ds) == len(scenarios)
    for i in range(0, len(scenarios), check_every):
        assert_sample_equal(ds[i], rasterize_sample(scenarios[i][1], get_grid(grid), raster))


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_synthetic_files_into_each_format(synth_inputs, tmp_path: Path, fmt: str):
    out = tmp_path / "ds"
    res = run(synth_inputs.files, out, format=fmt, grid="challenge", samples_per_shard=2)
    n = sum(synth_inputs.scenes)
    assert (res.num_tasks, res.tasks_run, res.tasks_skipped) == (3, 3, 0)
    assert (res.num_scenes, res.num_samples, res.num_rejects) == (n, n, 0)
    assert res.num_shards == sum(math.ceil(k / 2) for k in synth_inputs.scenes) == 4
    check_dataset(out, synth_inputs.files, "challenge")
    suffix = ".zarr" if fmt == "zarr" else ".tar"
    names = sorted(p.name for p in (out / "shards").iterdir() if p.name != "zarr.json")  # (zarr: shards/ is a group)
    a, b, c = (task_name(f) for f in synth_inputs.files)
    assert names == sorted([f"{a}-00000{suffix}", f"{a}-00001{suffix}", f"{b}-00000{suffix}", f"{c}-00000{suffix}"])
    assert sorted(p.name for p in (out / "_parts").iterdir()) == sorted(
        [f"{t}{e}" for t in (a, b, c) for e in (".json", ".parquet", ".rejects.jsonl")])
    assert (out / "rejects.jsonl").read_text() == ""
    meta = read_dataset_metadata(out)
    assert meta["format"] == fmt and meta["counts"]["samples"] == n and meta["counts"]["shards"] == 4
    resolved = json.loads((out / "resolved_config.json").read_text())
    assert resolved["config"]["format"] == fmt and resolved["config"]["grid"] == "challenge"
    assert [i["path"] for i in resolved["inputs"]] == [str(f.resolve()) for f in synth_inputs.files]


def test_paper_preset_with_all_gt_classes(synth_inputs, tmp_path: Path):
    out = tmp_path / "ds"
    raster = RasterConfig(gt_classes=("vehicles", "pedestrians", "cyclists"))
    res = run(synth_inputs.files[1:2], out, format="zarr", grid="paper", raster=raster)
    assert (res.num_samples, res.num_shards) == (2, 1)
    check_dataset(out, synth_inputs.files[1:2], "paper", raster)
    assert read_dataset_metadata(out)["grid"]["input_size"] == 768


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_real_sample_files(womd_dir: Path, tmp_path: Path, fmt: str):
    files = [womd_dir / "motion_data_one_scenario.tfrecord", womd_dir / "motion_data_one_example.tfrecord"]
    out = tmp_path / "ds"
    res = run(files, out, format=fmt, grid="challenge")
    assert (res.num_samples, res.num_rejects) == (2, 0)
    check_dataset(out, files, "challenge")
    assert sorted(r["scenario_id"] for r in read_manifest(out).to_pylist()) == ["637f20cafde22ff8", "a3bb37c25ce56418"]


def test_bad_records_are_rejected_and_the_run_goes_on(bad_inputs, tmp_path: Path):
    out = tmp_path / "ds"
    files = [bad_inputs.good, bad_inputs.corrupt, bad_inputs.garbage_record, bad_inputs.invalid_scenario,
             bad_inputs.not_tfrecord]
    res = run(files, out, format="webdataset", grid="challenge")
    assert (res.num_samples, res.num_rejects) == (bad_inputs.good_samples, 4)
    assert_valid(out)
    rejects = [json.loads(line) for line in (out / "rejects.jsonl").read_text().splitlines()]
    got = [(Path(r["path"]), r["record"], r["error"]) for r in rejects]
    assert got[:3] == list(bad_inputs.expected)
    assert Path(got[3][0]) == bad_inputs.not_tfrecord.resolve() and got[3][1] == 0
    from occflow_data.readers.tfrecord import iter_records

    # the offsets name the bad frames: record 1 starts right after record 0's frame
    first = next(iter_records(bad_inputs.garbage_record))
    assert rejects[1]["offset"] == 16 + len(first.data)
    assert "checksum" in rejects[0]["reason"] and "SDC" in rejects[2]["reason"].upper()
    rows = read_manifest(out).to_pylist()
    assert not any(r["source_file"] == str(bad_inputs.not_tfrecord.resolve()) for r in rows)
    assert sorted((r["source_file"], r["source_record"]) for r in rows if "corrupt" in r["source_file"]) == [
        (str(bad_inputs.corrupt.resolve()), 0), (str(bad_inputs.corrupt.resolve()), 2)]


def test_strict_stops_at_the_first_bad_record_keeping_complete_work(bad_inputs, tmp_path: Path):
    out = tmp_path / "ds"
    files = [bad_inputs.good, bad_inputs.corrupt]
    with pytest.raises(errors.CorruptRecordError) as exc:
        run(files, out, format="zarr", grid="challenge", strict=True, samples_per_shard=1)
    assert exc.value.path == str(bad_inputs.corrupt.resolve()) and exc.value.record == 1
    good, bad = task_name(bad_inputs.good), task_name(bad_inputs.corrupt)
    assert (out / "_parts" / f"{good}.parquet").is_file()  # the good file finished first
    assert not (out / "_parts" / f"{bad}.parquet").exists()
    assert not (out / "manifest.parquet").exists()
    # record 0 of the bad file was completely written; nothing half-written stays
    assert sorted(p.name for p in (out / "shards").iterdir()) == sorted([
        f"{bad}-00000.zarr", f"{good}-00000.zarr", f"{good}-00001.zarr"])
    res = run(files, out, format="zarr", grid="challenge", samples_per_shard=1)
    assert (res.tasks_run, res.tasks_skipped, res.num_samples, res.num_rejects) == (1, 1, 4, 1)
    assert_valid(out)


def test_rerun_rewrites_nothing(synth_inputs, tmp_path: Path, dataset_mtimes):
    out = tmp_path / "ds"
    first = run(synth_inputs.files, out, format="webdataset", grid="challenge")
    before = dataset_mtimes(out)
    again = run(synth_inputs.files, out, format="webdataset", grid="challenge", workers=2)
    assert (again.tasks_run, again.tasks_skipped, again.num_scenes) == (0, 3, 0)
    assert (again.num_samples, again.num_shards) == (first.num_samples, first.num_shards)
    assert dataset_mtimes(out) == before


def test_unfinished_task_is_redone_identically(synth_inputs, tmp_path: Path, dataset_digest, dataset_mtimes):
    out = tmp_path / "ds"
    run(synth_inputs.files, out, format="zarr", grid="challenge", samples_per_shard=2)
    want = dataset_digest(out)
    a, b, _ = (task_name(f) for f in synth_inputs.files)
    # what a kill while task `a` wrote its second shard leaves: no part file, a temp shard, no merged files
    (out / "_parts" / f"{a}.parquet").unlink()
    (out / "manifest.parquet").unlink()
    leftover = out / "shards" / f".{a}-00001.zarr.tmp-4242-0a1b2c3d"
    leftover.mkdir()
    (leftover / "zarr.json").write_text("{}")
    merge_temp = out / ".manifest.parquet.tmp-4242-0a1b2c3d"
    merge_temp.write_bytes(b"PAR1")
    untouched = {k: v for k, v in dataset_mtimes(out).items() if b in k}
    res = run(synth_inputs.files, out, format="zarr", grid="challenge", samples_per_shard=2)
    assert (res.tasks_run, res.tasks_skipped) == (1, 2)
    assert not leftover.exists() and not merge_temp.exists()
    assert dataset_digest(out) == want
    assert {k: v for k, v in dataset_mtimes(out).items() if b in k} == untouched


def test_missing_shard_makes_its_task_redo(synth_inputs, tmp_path: Path, dataset_digest):
    out = tmp_path / "ds"
    run(synth_inputs.files[:1], out, format="webdataset", grid="challenge", samples_per_shard=2)
    want = dataset_digest(out)
    (out / "shards" / f"{task_name(synth_inputs.files[0])}-00001.tar").unlink()
    res = run(synth_inputs.files[:1], out, format="webdataset", grid="challenge", samples_per_shard=2)
    assert res.tasks_run == 1 and dataset_digest(out) == want


def test_processes_give_the_same_bytes_as_inline(synth_inputs, tmp_path: Path, dataset_digest):
    run(synth_inputs.files, tmp_path / "one", format="webdataset", grid="challenge", workers=1)
    run(synth_inputs.files, tmp_path / "two", format="webdataset", grid="challenge", workers=2)
    assert dataset_digest(tmp_path / "one") == dataset_digest(tmp_path / "two")


def test_added_inputs_extend_the_dataset(synth_inputs, tmp_path: Path, dataset_digest):
    out = tmp_path / "ds"
    run(synth_inputs.files[:1], out, format="zarr", grid="challenge")
    res = run(synth_inputs.files, out, format="zarr", grid="challenge")
    assert (res.tasks_run, res.tasks_skipped, res.num_samples) == (2, 1, sum(synth_inputs.scenes))
    run(synth_inputs.files, tmp_path / "fresh", format="zarr", grid="challenge")
    assert dataset_digest(out) == dataset_digest(tmp_path / "fresh")


@pytest.mark.parametrize(
    "changes, match",
    [({"grid": "paper"}, r"grid: 'challenge' there, 'paper' now"),
     ({"format": "webdataset"}, r"format: 'zarr' there, 'webdataset' now"),
     ({"samples_per_shard": 5}, r"samples_per_shard: 32 there, 5 now")],
)
def test_other_settings_into_the_same_dir_are_refused(synth_inputs, tmp_path: Path, dataset_mtimes, changes, match):
    out = tmp_path / "ds"
    run(synth_inputs.files[1:2], out, format="zarr", grid="challenge")
    before = dataset_mtimes(out)
    kw = {"format": "zarr", "grid": "challenge", **changes}
    with pytest.raises(JobConfigError, match=match):
        run(synth_inputs.files[1:2], out, **kw)
    assert dataset_mtimes(out) == before


def test_dropped_inputs_and_foreign_dirs_are_refused(synth_inputs, tmp_path: Path):
    out = tmp_path / "ds"
    run(synth_inputs.files[:2], out, format="zarr", grid="challenge")
    with pytest.raises(JobConfigError, match=r"holds outputs of input files not given in this run"):
        run(synth_inputs.files[:1], out, format="zarr", grid="challenge")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.txt").write_text("keep me")
    with pytest.raises(JobConfigError, match=r"not a rasterize output directory"):
        run(synth_inputs.files[:1], foreign, format="zarr", grid="challenge")
    assert sorted(p.name for p in foreign.iterdir()) == ["thesis.txt"]


def test_missing_inputs_are_an_error(tmp_path: Path):
    with pytest.raises(JobConfigError, match=r"input file .*nope.tfrecord does not exist"):
        run([tmp_path / "nope.tfrecord"], tmp_path / "ds", grid="challenge")
    with pytest.raises(JobConfigError, match=r"matches no file"):
        run([str(tmp_path / "*.tfrecord")], tmp_path / "ds", grid="challenge")
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize("ground_truth", [True, False])
def test_write_dataset_and_rasterize_write_the_same_metadata(synth_inputs, tmp_path: Path, ground_truth: bool):
    from occflow_data.dataset import write_dataset
    from occflow_data.synth import write_test_split_tfrecord

    raster = RasterConfig(gt_classes=("vehicles", "cyclists"))
    src = synth_inputs.files[1]
    if not ground_truth:
        write_test_split_tfrecord(src, tmp_path / "testing.tfrecord")
        src = tmp_path / "testing.tfrecord"
    run([src], tmp_path / "a", format="zarr", grid="challenge", raster=raster)
    samples = list(open_dataset(tmp_path / "a"))
    write_dataset(tmp_path / "b", "zarr", samples, get_grid("challenge"), raster.to_metadata())
    a, b = read_dataset_metadata(tmp_path / "a"), read_dataset_metadata(tmp_path / "b")
    assert a.pop("counts")["samples"] == b.pop("counts")["samples"] == len(samples)
    assert a == b and a["has_ground_truth"] is ground_truth and a["gt_classes"] == ["vehicles", "cyclists"]
    assert any(k.startswith("gt_") for k in a["sample_keys"]) is ground_truth
