"""RasterizeJobConfig, input expansion and task naming (no rasterizing here; see test_rasterize.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from occflow_data.raster.config import RasterConfig
from occflow_data.jobs.config import JobConfigError, RasterizeJobConfig, raster_config_from_dict
from occflow_data.jobs.inputs import expand_inputs, task_name
from occflow_data.jobs.parts import _owned_by, shard_name


def test_dict_round_trip_and_defaults():
    cfg = RasterizeJobConfig(inputs=["a.tfrecord"], out="ds", raster=RasterConfig(gt_classes=("vehicles", "cyclists")))
    assert cfg.inputs == ("a.tfrecord",)
    assert (cfg.format, cfg.grid, cfg.workers, cfg.executor, cfg.strict) == ("zarr", "paper", 1, "local", False)
    d = json.loads(json.dumps(cfg.to_dict()))
    assert d["raster"]["gt_classes"] == ["vehicles", "cyclists"]
    assert RasterizeJobConfig.from_dict(d) == cfg


def test_json_file_with_flag_overrides(tmp_path: Path):
    f = tmp_path / "job.json"
    f.write_text(json.dumps({"inputs": ["x.tfrecord"], "out": "o", "format": "webdataset", "grid": "challenge",
                             "raster": {"gt_classes": ["vehicles", "pedestrians"], "line_width_m": 0.5}}))
    cfg = RasterizeJobConfig.from_json_file(f, grid="paper", workers=3)
    assert (cfg.format, cfg.grid, cfg.workers, cfg.out) == ("webdataset", "paper", 3, "o")
    assert cfg.raster == RasterConfig(gt_classes=("vehicles", "pedestrians"), line_width_m=0.5)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"format": "hdf5"}, r"unknown format 'hdf5'; choose one of \('zarr', 'webdataset'\)"),
        ({"grid": "huge"}, r"unknown grid preset 'huge'"),
        ({"executor": "dask"}, r"unknown executor 'dask'"),
        ({"workers": 0}, r"job config workers: 0 is outside 1 <= x <= 4096"),
        ({"workers": "2"}, r'job config workers: "2" is not an integer'),
        ({"samples_per_shard": 0}, r"job config samples_per_shard: 0 is outside 1 <= x"),
        ({"window_stride": True}, r"job config window_stride: true is not an integer"),
        ({"strict": "no"}, r'job config strict: "no" is not true or false'),
        ({"inputs": ["a", None]}, r'job config inputs: \["a", null\] holds null, which is not a string'),
        ({"raster": {"line_width_m": float("inf")}}, r"raster config line_width_m: Infinity is not a finite number"),
        ({"raster": {"stop_sign_radius_m": -1}}, r"raster config stop_sign_radius_m: -1 is outside 0 < x <= 100"),
        ({"raster": {"with_input_3d": 0}}, r"raster config with_input_3d: 0 is not true or false"),
        ({"address": "1.2.3.4:6379"}, r"only used by the ray executor"),
        ({"inputs": []}, r"no INPUT files"),
        ({"raster": {"gt_classes": ["vehicles", "trucks"]}}, r"unknown ground-truth classes \['trucks'\]"),
        ({"raster": {"colour": 1}}, r"unknown raster config keys \['colour'\]"),
        ({"speed": 1}, r"unknown job config keys \['speed'\]"),
    ],
)
def test_bad_config_is_refused_with_the_choices(changes, match):
    with pytest.raises(JobConfigError, match=match):
        RasterizeJobConfig.from_dict({"inputs": ["a"], "out": "o", **changes})


def test_unreadable_config_file(tmp_path: Path):
    f = tmp_path / "job.json"
    f.write_text("{not json")
    with pytest.raises(JobConfigError, match="cannot read config file"):
        RasterizeJobConfig.from_json_file(f)
    f.write_text("[1, 2]")
    with pytest.raises(JobConfigError, match="must hold a JSON object"):
        RasterizeJobConfig.from_json_file(f)


def test_gt_classes_from_comma_string():
    assert raster_config_from_dict({"gt_classes": "vehicles,pedestrians"}).gt_classes == ("vehicles", "pedestrians")


def test_output_settings_ignore_how_the_job_runs():
    a = RasterizeJobConfig(inputs=["a"], out="o", workers=1)
    b = RasterizeJobConfig(inputs=["b", "c"], out="p", workers=4, executor="ray", address="h:1", strict=True)
    assert a.output_settings() == b.output_settings()
    assert a.output_settings() != RasterizeJobConfig(inputs=["a"], out="o", grid="challenge").output_settings()


def test_expand_inputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    for name in ("b.tfrecord-00001", "a.tfrecord-00000", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "sub.tfrecord-dir").mkdir()
    monkeypatch.chdir(tmp_path)
    got = expand_inputs(("*.tfrecord*", "a.tfrecord-00000", str(tmp_path / "b.tfrecord-00001")))
    assert got == [tmp_path.resolve() / "a.tfrecord-00000", tmp_path.resolve() / "b.tfrecord-00001"]
    with pytest.raises(JobConfigError, match=r"input file missing.tfrecord does not exist"):
        expand_inputs(("missing.tfrecord",))
    with pytest.raises(JobConfigError, match=r"input pattern '\*.zarr' matches no file"):
        expand_inputs(("*.zarr",))
    with pytest.raises(JobConfigError, match=r"is not a file"):
        expand_inputs(("sub.tfrecord-dir",))


def test_task_names_are_deterministic_and_unique(tmp_path: Path):
    a, b = tmp_path / "x" / "training.tfrecord-00000-of-01000", tmp_path / "y" / "training.tfrecord-00000-of-01000"
    na, nb = task_name(a), task_name(b)
    assert na == task_name(a) and na != nb
    assert na.startswith("training.tfrecord-00000-of-01000-") and len(na.rsplit("-", 1)[1]) == 8
    assert task_name(tmp_path / "we ird:name") .startswith("we_ird_name-")
    assert shard_name(na, 3, "zarr") == f"{na}-00003.zarr"
    assert shard_name(na, 12, "webdataset") == f"{na}-00012.tar"


def test_which_files_a_task_owns():
    name = "f.tfrecord-1a2b3c4d"
    for entry in (f"{name}-00000.zarr", f"{name}-00012.tar", f".{name}-00001.tar.tmp-77-0a1b2c3d", f"{name}.parquet",
                  f".{name}.parquet.tmp-12-deadbeef", f"{name}.rejects.jsonl", f".{name}-00003.zarr.old-01234567"):
        assert _owned_by(name, entry), entry
    for entry in ("f.tfrecord-9a2b3c4d-00000.zarr", f"{name}x-00000.tar", f"{name}-000001.tar", "other.parquet",
                  f"{name}-abc.tar", f".{name}-00001.tar.tmp-77", f".{name}.parquet.tmp-mine", f"{name}.json.bak",
                  f".{name}-00003.zarr.old-backup"):
        assert not _owned_by(name, entry), entry
