"""The real WOMD samples, rasterized at the paper grid, survive both shard formats bit for bit."""

import pytest

from occflow_data.schema import PAPER


@pytest.fixture(scope="module")
def real_samples(womd_dir):
    from occflow_data.raster.sample import rasterize_sample
    from occflow_data.readers.womd import read_scenarios

    return [rasterize_sample(read_scenarios(womd_dir / f)[0], PAPER)
            for f in ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord")]


def test_real_samples_roundtrip_and_validate(tmp_path, real_samples, builders, fmt):
    root = builders.write_dataset(tmp_path / "ds", fmt, real_samples, per_shard=2, grid=PAPER)
    from occflow_data.storage import open_dataset, read_manifest, validate_dataset

    ds = open_dataset(root)
    assert [s["scenario_id"] for s in ds] == ["637f20cafde22ff8", "a3bb37c25ce56418"]
    for expected, got in zip(real_samples, ds, strict=True):
        builders.assert_same_sample(expected, got)
    sizes = read_manifest(root)["byte_size"].to_pylist()
    assert max(sizes) <= 0.35e6, sizes  # the paper-preset size target
    assert validate_dataset(root).ok
