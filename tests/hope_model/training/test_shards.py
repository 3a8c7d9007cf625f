"""hope-train's training data: several dataset directories as one, a fixed fraction of them, clear errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hope_model.training.shards import MultiShardBatchStream, check_shard_dirs, shard_dirs
from occflow_data.errors import SchemaMismatchError
from occflow_data.storage import read_dataset_metadata, write_dataset_metadata
from occflow_data.torch_adapters import ShardBatchStream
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


def _ids(stream) -> list[str]:
    return [sid for b in stream for sid in b["scenario_id"]]


def test_one_directory_reads_what_shard_batch_stream_reads(dirs):
    for epoch in (0, 1):
        kw = dict(batch_size=2, seed=5, epoch=epoch, columns=COLUMNS, packed=True)
        ours = MultiShardBatchStream([str(dirs["a"])], **kw)
        ref = ShardBatchStream(dirs["a"], **kw)
        assert ours.plan == ref.plan
        got, want = list(ours), list(ref)
        assert [b["scenario_id"] for b in got] == [b["scenario_id"] for b in want]
        assert [b["_batch_index"] for b in got] == [0, 1]
        assert all(g["gt_vehicles_observed_occupancy"].dense().equal(w["gt_vehicles_observed_occupancy"].dense())
                   for g, w in zip(got, want))


def test_several_directories_are_one_dataset(dirs):
    stream = MultiShardBatchStream([str(dirs["a"]), str(dirs["b"])], batch_size=1, seed=0, columns=COLUMNS)
    assert stream.num_samples == 8 and stream.shard_sizes == [2, 2, 1, 2, 1]
    from occflow_data.storage import read_manifest

    everything = read_manifest(dirs["a"]).column("scenario_id").to_pylist() + read_manifest(dirs["b"]).column(
        "scenario_id").to_pylist()
    assert sorted(_ids(stream)) == sorted(everything)  # each sample once an epoch
    # batches that mix the two directories are collated from both
    mixed = MultiShardBatchStream([str(dirs["a"]), str(dirs["b"])], batch_size=8, seed=0, columns=COLUMNS)
    (batch,) = list(mixed)
    assert sorted(batch["scenario_id"]) == sorted(everything)
    assert tuple(batch["gt_vehicles_observed_occupancy"].shape) == (8, 8, 256, 256)
    # two ranks split them without overlap, resumable at a batch
    r0, r1 = (MultiShardBatchStream([str(dirs["a"]), str(dirs["b"])], batch_size=2, rank=r, world_size=2,
                                    columns=COLUMNS) for r in (0, 1))
    assert not set(_ids(r0)) & set(_ids(r1)) and len(_ids(r0)) == len(_ids(r1)) == 4
    tail = MultiShardBatchStream([str(dirs["a"]), str(dirs["b"])], batch_size=2, rank=0, world_size=2,
                                 columns=COLUMNS, start_batch=1)
    assert _ids(tail) == _ids(r0)[2:]


def test_fraction_is_a_fixed_subset_whatever_the_sharding(dirs):
    def kept(root, fraction, seed=0):
        s = MultiShardBatchStream([str(root)], batch_size=1, columns=COLUMNS, fraction=fraction, subset_seed=seed,
                                  seed=3)
        return sorted(_ids(s)), s.num_samples

    two, n = kept(dirs["a"], 0.4)
    assert n == 2  # round(0.4 * 5)
    assert kept(dirs["a_resharded"], 0.4)[0] == two  # the same scenarios from other shards
    assert kept(dirs["a"], 0.4, seed=1)[0] != two or kept(dirs["a"], 0.4, seed=2)[0] != two
    assert kept(dirs["a"], 0.01)[1] == 1  # never empty
    assert set(kept(dirs["a"], 0.6)[0]) > set(two)  # a larger fraction keeps the smaller one's scenarios
    with pytest.raises(ValueError, match="fraction must be in \\(0, 1\\]"):
        MultiShardBatchStream([str(dirs["a"])], batch_size=1, fraction=0.0)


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
