"""The reading plan: one rank's epoch of one dataset or several read as one, a fixed fraction of them; torch-free."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from occflow_data.dataset import open_dataset, read_manifest
from occflow_data.torch_adapters import ShardBatchStream, plan_epoch, select_samples, shard_sizes
from occflow_testing import train_data

COLUMNS = ["scenario_id", "gt_vehicles_observed_occupancy"]


@pytest.fixture(scope="module")
def dirs(tmp_path_factory) -> dict[str, Path]:
    """5 scenes as zarr shards of 2, the same 5 as webdataset shards of 3, and 3 others as webdataset shards of 2."""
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


@pytest.mark.parametrize("world", [1, 2, 3, 4])
def test_plan_splits_ranks_disjoint_equal_and_identically_shuffled(world):
    sizes = [5, 3, 8, 1, 6, 2, 4]
    total = sum(sizes)
    plans = [plan_epoch(sizes, epoch=2, rank=r, world_size=world, batch_size=2, seed=7) for r in range(world)]
    blocks = [set(p.indices) for p in plans]
    assert all(len(p.indices) == total // world for p in plans)
    assert len({p.num_batches for p in plans}) == 1  # equal batches per rank: no DDP rank waits forever
    assert sum(len(b) for b in blocks) == len(set().union(*blocks)) == world * (total // world)  # disjoint
    # (disjointness across independently computed plans means every rank derived the same shard order)
    starts = np.cumsum([0] + sizes)
    shard_of = lambda i: int(np.searchsorted(starts, i, side="right") - 1)  # noqa: E731
    # whole shards per rank except at block edges: each rank touches at most (its shards + 2) shards
    for b in blocks:
        assert len({shard_of(i) for i in b}) <= len(sizes) // world + 2
    again = plan_epoch(sizes, epoch=2, rank=world - 1, world_size=world, batch_size=2, seed=7)
    assert again == plans[-1]  # a pure function of (sizes, epoch, rank, world, seed)
    other_epoch = plan_epoch(sizes, epoch=3, rank=0, world_size=world, batch_size=2, seed=7)
    assert other_epoch.indices != plans[0].indices


def test_plan_pad_covers_everything_and_drop_rejects_too_small():
    sizes = [3, 2]
    plans = [plan_epoch(sizes, epoch=0, rank=r, world_size=2, batch_size=1, seed=0, equalize="pad") for r in range(2)]
    assert [len(p.indices) for p in plans] == [3, 3]
    assert set(plans[0].indices) | set(plans[1].indices) == set(range(5))
    with pytest.raises(ValueError, match="cannot be split over 8 ranks"):
        plan_epoch([3, 2], epoch=0, rank=0, world_size=8, batch_size=1, seed=0)
    with pytest.raises(ValueError, match="make no batch of 4"):
        plan_epoch([3, 2], epoch=0, rank=0, world_size=2, batch_size=4, seed=0)


def test_the_plan_module_imports_no_torch():
    """plan.py needs numpy alone: loaded by path in a fresh interpreter, torch stays out of sys.modules."""
    import occflow_data.torch_adapters.plan as plan

    code = ("import importlib.util, sys; s = importlib.util.spec_from_file_location('plan', sys.argv[1]); "
            "m = sys.modules['plan'] = importlib.util.module_from_spec(s); s.loader.exec_module(m); "
            "m.plan_epoch([2, 1], epoch=0, rank=0, world_size=1, batch_size=1, seed=0); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, plan.__file__], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_samples_of_several_datasets_are_one_flat_list(dirs):
    manifests = [open_dataset(dirs[k]).manifest for k in ("a", "b")]
    s = select_samples([str(dirs["a"]), str(dirs["b"])], manifests)
    assert s.num_samples == 8 and s.shard_sizes == (2, 2, 1, 2, 1)
    assert s.which.tolist() == [0] * 5 + [1] * 3 and s.local.tolist() == [0, 1, 2, 3, 4, 0, 1, 2]
    assert s.scenario_indices()[5] == (str(dirs["b"]), 0)
    assert shard_sizes(manifests[0]) == shard_sizes(open_dataset(dirs["a"])) == [2, 2, 1]
    # a fraction keeps whole-dataset positions, so the shard sizes are those of the kept samples
    kept = select_samples([str(dirs["a"])], manifests[:1], fraction=0.6, subset_seed=4)
    assert kept.num_samples == 3 and sum(kept.shard_sizes) == 3 and np.all(np.diff(kept.local) > 0)


def test_several_directories_are_one_dataset(dirs):
    stream = ShardBatchStream([dirs["a"], dirs["b"]], batch_size=1, seed=0, columns=COLUMNS)
    assert stream.num_samples == 8 and stream.shard_sizes == [2, 2, 1, 2, 1]
    everything = read_manifest(dirs["a"]).column("scenario_id").to_pylist() + read_manifest(dirs["b"]).column(
        "scenario_id").to_pylist()
    assert sorted(_ids(stream)) == sorted(everything)  # each sample once an epoch
    # batches that mix the two directories are collated from both
    mixed = ShardBatchStream([dirs["a"], dirs["b"]], batch_size=8, seed=0, columns=COLUMNS)
    (batch,) = list(mixed)
    assert sorted(batch["scenario_id"]) == sorted(everything)
    assert tuple(batch["gt_vehicles_observed_occupancy"].shape) == (8, 8, 256, 256)
    # two ranks split them without overlap, resumable at a batch
    r0, r1 = (ShardBatchStream([dirs["a"], dirs["b"]], batch_size=2, rank=r, world_size=2, columns=COLUMNS)
              for r in (0, 1))
    assert not set(_ids(r0)) & set(_ids(r1)) and len(_ids(r0)) == len(_ids(r1)) == 4
    tail = ShardBatchStream([dirs["a"], dirs["b"]], batch_size=2, rank=0, world_size=2, columns=COLUMNS,
                            start_batch=1)
    assert _ids(tail) == _ids(r0)[2:]


def test_fraction_is_a_fixed_subset_whatever_the_sharding(dirs):
    def kept(root, fraction, seed=0):
        s = ShardBatchStream(root, batch_size=1, columns=COLUMNS, fraction=fraction, subset_seed=seed, seed=3)
        return sorted(_ids(s)), s.num_samples

    two, n = kept(dirs["a"], 0.4)
    assert n == 2  # round(0.4 * 5)
    assert kept(dirs["a_resharded"], 0.4)[0] == two  # the same scenarios from other shards
    assert kept(dirs["a"], 0.4, seed=1)[0] != two or kept(dirs["a"], 0.4, seed=2)[0] != two
    assert kept(dirs["a"], 0.01)[1] == 1  # never empty
    assert set(kept(dirs["a"], 0.6)[0]) > set(two)  # a larger fraction keeps the smaller one's scenarios
    with pytest.raises(ValueError, match="fraction must be in \\(0, 1\\]"):
        ShardBatchStream(dirs["a"], batch_size=1, fraction=0.0)

