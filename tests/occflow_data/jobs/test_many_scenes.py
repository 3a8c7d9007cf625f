"""The acceptance run: 64 synthetic scenes in 4 files plus the real sample files, 2 worker processes, validate
passes."""

from __future__ import annotations

from pathlib import Path

import pytest

from occflow_data.dataset import open_dataset, read_manifest, validate_dataset
from occflow_data.jobs import RasterizeJobConfig, rasterize_dataset


@pytest.fixture(scope="module")
def synth_64(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord

    d = tmp_path_factory.mktemp("synth64")
    files = []
    for i in range(4):
        f = d / f"training.tfrecord-{i:05d}-of-00004"
        writer = write_example_tfrecord if i == 3 else write_scenario_tfrecord
        writer(f, generate_scenarios(16, seed=1000 + i))
        files.append(f)
    return files


def test_64_synthetic_scenes_and_the_real_files(synth_64, womd_dir: Path, tmp_path: Path):
    files = [*synth_64, womd_dir / "motion_data_one_scenario.tfrecord", womd_dir / "motion_data_one_example.tfrecord"]
    out = tmp_path / "ds"
    res = rasterize_dataset(RasterizeJobConfig(inputs=tuple(map(str, files)), out=str(out), format="webdataset",
                                               grid="challenge", workers=2, samples_per_shard=8, progress=False))
    assert (res.num_tasks, res.num_scenes, res.num_samples, res.num_rejects, res.num_shards) == (6, 66, 66, 0, 10)
    report = validate_dataset(out)
    assert report.ok, report
    ids = read_manifest(out).column("scenario_id").to_pylist()
    assert len(set(ids)) == 66 and {"637f20cafde22ff8", "a3bb37c25ce56418"} <= set(ids)
    ds = open_dataset(out, columns=["gt_vehicles_observed_occupancy"])
    occupied = sum(int(s["gt_vehicles_observed_occupancy"].any()) for s in ds)
    assert occupied >= 60  # nearly every scene has some vehicle in view in the future
