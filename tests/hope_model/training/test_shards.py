"""hope-train's training directories: one grid and schema, every column the model reads, or a clear error."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hope_model.training.shards import check_shard_dirs, shard_dirs
from occflow_data.errors import SchemaMismatchError
from occflow_data.dataset import read_dataset_metadata, write_dataset_metadata
from occflow_testing import train_data

COLUMNS = ["scenario_id", "gt_vehicles_observed_occupancy"]



@pytest.fixture(scope="module")
def dirs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("multi")
    h = train_data
    a, b = h.rasterized_samples(5, seed=61), h.rasterized_samples(3, seed=62)
    return {
        "a": h.write_dataset(root / "a", a, "zarr", per_shard=2),
        "b": h.write_dataset(root / "b", b, "webdataset", per_shard=2),
        "a_resharded": h.write_dataset(root / "a3", a, "webdataset", per_shard=3),
    }


def test_directories_of_another_grid_or_without_a_column_are_refused(dirs, tmp_path):
    assert shard_dirs("x") == ["x"] and shard_dirs(["x", "y"]) == ["x", "y"]
    assert check_shard_dirs([str(dirs["a"]), str(dirs["b"])], COLUMNS) == "challenge"
    bad = tmp_path / "bad"
    shutil.copytree(dirs["b"], bad)
    meta = read_dataset_metadata(bad)
    write_dataset_metadata(bad, {**meta, "grid": {**meta["grid"], "name": "paper"}})
    with pytest.raises(SchemaMismatchError, match="grid preset 'paper' but .* is at 'challenge'") as e:
        check_shard_dirs([str(dirs["a"]), str(bad)])
    assert str(bad) in str(e.value)
    write_dataset_metadata(bad, {**meta, "schema_version": 999})
    with pytest.raises(SchemaMismatchError, match="schema version 999"):
        check_shard_dirs([str(dirs["a"]), str(bad)])
    with pytest.raises(SchemaMismatchError, match="lacks \\['gt_pedestrians_flow'\\]"):
        check_shard_dirs([str(dirs["a"])], ["scenario_id", "gt_pedestrians_flow"])
    with pytest.raises(ValueError, match="no training dataset directory"):
        check_shard_dirs([])
