"""The grid preset a dataset was rasterized at, as its metadata.json records it (hope-train, hope-predict read it)."""

import shutil

import pytest

from occflow_data.errors import SchemaMismatchError, ShardError
from occflow_data.dataset import read_dataset_metadata, write_dataset_metadata
from occflow_data.dataset.metadata import check_grid, dataset_grid


def test_dataset_grid_and_check_grid(dataset_dir, tmp_path):
    assert dataset_grid(dataset_dir) == "challenge"
    check_grid(dataset_dir, "challenge", "the model")  # the same preset: no error
    with pytest.raises(SchemaMismatchError, match="grid preset 'challenge' but the model is at 'paper'") as e:
        check_grid(dataset_dir, "paper", "the model")
    assert e.value.path == str(dataset_dir / "metadata.json")

    bad = tmp_path / "bad"
    shutil.copytree(dataset_dir, bad)
    meta = read_dataset_metadata(bad)
    write_dataset_metadata(bad, {**meta, "grid": {"supersample": 1}})
    with pytest.raises(SchemaMismatchError, match="names no grid preset"):
        dataset_grid(bad)
    write_dataset_metadata(bad, {**meta, "schema_version": 999})
    with pytest.raises(SchemaMismatchError, match="schema version 999"):
        dataset_grid(bad)
    with pytest.raises(ShardError, match="no metadata.json"):
        dataset_grid(tmp_path)


def test_a_preset_named_with_other_numbers_is_refused():
    """Hostile metadata: a grid called "challenge" with a margin that makes every expected array 9 GB."""
    from occflow_data.dataset.metadata import grid_from_metadata

    meta = {"grid": {"name": "challenge", "supersample": 1, "margin": 2000}}
    with pytest.raises(ValueError, match="the preset has 1 and 0"):
        grid_from_metadata(meta)
    with pytest.raises(ValueError, match="not a grid's"):
        grid_from_metadata({"grid": {"name": "mine", "supersample": "2", "margin": 0}})
    assert grid_from_metadata({"grid": {"name": "mine", "supersample": 2, "margin": 4}}).input_size == 528
