"""The real WOMD samples, rasterized at the paper grid, survive both shard formats bit for bit: written from the
compact layers (as `occflow-data rasterize` writes them) and from the dense SPEC arrays."""

import numpy as np
import pytest

from occflow_data.schema import PAPER


@pytest.fixture(scope="module")
def real_scenes(womd_dir):
    from occflow_data.readers.womd import read_scenarios

    return [
        read_scenarios(womd_dir / f)[0]
        for f in ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord")
    ]


@pytest.mark.parametrize("source", ["compact", "dense"])
def test_real_samples_roundtrip_and_validate(tmp_path, real_scenes, builders, fmt, source):
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.dataset import open_dataset, read_manifest, validate_dataset

    compact = [rasterize_compact(s, PAPER) for s in real_scenes]
    dense = [c.to_dense() for c in compact]
    root = builders.write_dataset(
        tmp_path / "ds", fmt, compact if source == "compact" else dense, per_shard=2, grid=PAPER
    )
    ds = open_dataset(root)
    assert [s["scenario_id"] for s in ds] == ["637f20cafde22ff8", "a3bb37c25ce56418"]
    for expected, got in zip(dense, ds, strict=True):
        builders.assert_same_sample(expected, got)
    sizes = read_manifest(root)["byte_size"].to_pylist()
    assert max(sizes) <= (0.15e6 if source == "compact" else 0.2e6), sizes  # a regression guard, not the target
    report = validate_dataset(root)
    assert report.ok, report.summary()
    rows = read_manifest(root).to_pylist()
    assert [r["num_voxels"] for r in rows] == [len(d["input_3d_coords"]) for d in dense]


def test_occupancy_only_read_of_a_real_sample(tmp_path, real_scenes, builders, fmt):
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.dataset import open_dataset

    compact = rasterize_compact(real_scenes[1], PAPER)
    root = builders.write_dataset(tmp_path / "ds", fmt, [compact], per_shard=1, grid=PAPER)
    got = open_dataset(root, columns=["input_2d"], channels="occupancy")[0]["input_2d"]
    want = compact.input_2d()[:22]
    assert got.shape == want.shape and got.tobytes() == want.tobytes() and np.count_nonzero(want) > 1000
