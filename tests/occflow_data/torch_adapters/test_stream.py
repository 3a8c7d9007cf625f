"""Torch adapters over real shards: collate layout, rank/worker splits, shuffles identical across ranks, resume."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler

from occflow_data.dataset import open_dataset
from occflow_data.torch_adapters import ShardBatchStream, ShardDataset, collate_samples
from occflow_testing import train_data


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    """The same 7 synthetic scenes as zarr and as webdataset shards of 2 (last shard 1)."""
    h = train_data
    samples = h.rasterized_samples(7, seed=3)
    root = tmp_path_factory.mktemp("adapters")
    return {fmt: h.write_dataset(root / fmt, samples, fmt, per_shard=2) for fmt in ("zarr", "webdataset")}


def test_collate_builds_batch_first_sparse_coords():
    a = {
        "scenario_id": "a",
        "input_2d": np.ones((98, 4, 4), np.float32),
        "input_3d_coords": np.array([[0, 1, 2], [3, 0, 0]], np.int32),
        "input_3d_feats": np.eye(6, dtype=np.float32)[:2],
    }
    b = {"scenario_id": "b", "input_2d": np.zeros((98, 4, 4), np.float32),
         "input_3d_coords": np.array([[10, 3, 3]], np.int32), "input_3d_feats": np.full((1, 6), 7, np.float32)}
    batch = collate_samples([a, b])
    assert batch["scenario_id"] == ["a", "b"]
    assert (
        batch["input_2d"].shape == (2, 98, 4, 4)
        and batch["input_2d"][0].sum() == 98 * 16
        and batch["input_2d"][1].sum() == 0
    )
    assert batch["input_3d_coords"].dtype == torch.int32
    assert batch["input_3d_coords"].tolist() == [[0, 0, 1, 2], [0, 3, 0, 0], [1, 10, 3, 3]]
    assert batch["input_3d_feats"].tolist() == [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [7] * 6]
    with pytest.raises(ValueError, match="at least one"):
        collate_samples([])


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_map_dataset_reads_what_storage_reads(datasets, fmt):
    ds = ShardDataset(datasets[fmt])
    ref = open_dataset(datasets[fmt])
    assert len(ds) == 7
    x = ds[4]
    assert x["scenario_id"] == ref[4]["scenario_id"]
    assert np.array_equal(x["input_2d"], ref[4]["input_2d"]) and x["input_2d"].any()
    clone = pickle.loads(pickle.dumps(ds))  # what a spawned DataLoader worker gets
    assert clone._store._ds is None and clone[4]["scenario_id"] == x["scenario_id"]
    with pytest.raises(IndexError, match="out of range"):
        ds[7]
    sampler = DistributedSampler(ds, num_replicas=2, rank=1, shuffle=False)
    loader = DataLoader(ShardDataset(datasets[fmt], columns=["scenario_id", "sdc_pose"]), batch_size=2,
                        sampler=sampler, collate_fn=collate_samples)
    got = [sid for b in loader for sid in b["scenario_id"]]
    assert got == [ref[i]["scenario_id"] for i in (1, 3, 5, 0)]  # DistributedSampler pads rank 1 with sample 0


def _ids(loader) -> list[tuple[int, tuple[str, ...]]]:
    return [(b["_batch_index"], tuple(b["scenario_id"])) for b in loader]


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_stream_order_is_independent_of_workers_and_resumable(datasets, fmt):
    kw = dict(batch_size=2, world_size=1, rank=0, seed=5, epoch=1, columns=["scenario_id", "sdc_pose"])
    base = ShardBatchStream(datasets[fmt], **kw)
    assert base.plan.num_batches == 3 and len(base) == 3
    plain = _ids(DataLoader(base, batch_size=None, num_workers=0))
    ref = open_dataset(datasets[fmt], columns=["scenario_id"])
    assert plain == [(b, tuple(ref[i]["scenario_id"] for i in base.plan.batch(b))) for b in range(3)]
    two = _ids(DataLoader(ShardBatchStream(datasets[fmt], **kw), batch_size=None, num_workers=2))
    assert two == plain
    resumed = _ids(DataLoader(ShardBatchStream(datasets[fmt], start_batch=1, **kw), batch_size=None, num_workers=2))
    assert resumed == plain[1:]
    with pytest.raises(ValueError, match="start_batch 4 outside"):
        ShardBatchStream(datasets[fmt], start_batch=4, **kw)


def test_stream_ranks_are_disjoint_with_equal_batches(datasets):
    kw = dict(batch_size=1, world_size=3, seed=0, epoch=0, columns=["scenario_id"])
    per_rank = [[sid for b in ShardBatchStream(datasets["webdataset"], rank=r, **kw) for sid in b["scenario_id"]]
                for r in range(3)]
    assert [len(p) for p in per_rank] == [2, 2, 2]  # 7 samples: one dropped so all ranks step together
    flat = [s for p in per_rank for s in p]
    assert len(set(flat)) == 6


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_read_batch_equals_collate_of_the_samples(datasets, fmt):
    from occflow_data.torch_adapters import read_batch

    ds = open_dataset(datasets[fmt])
    got = read_batch(ds, [3, 0])
    ref = collate_samples([ds[3], ds[0]])
    assert set(got) == set(ref) and got["scenario_id"] == ref["scenario_id"]
    for k, v in ref.items():
        if torch.is_tensor(v):
            assert got[k].dtype == v.dtype and got[k].shape == v.shape, k
            assert got[k].numpy().tobytes() == v.numpy().tobytes(), k
    assert got["input_2d"].any()
    # Inside workers the rasters decode into tensors born in shared memory.
    stream = ShardBatchStream(datasets[fmt], batch_size=2, seed=0, epoch=0)
    for batch in DataLoader(stream, batch_size=None, num_workers=2):
        ref = collate_samples([ds[i] for i in stream.plan.batch(batch["_batch_index"])])
        assert batch["input_2d"].numpy().tobytes() == ref["input_2d"].numpy().tobytes()


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_batches_made_in_process_reuse_only_dropped_arrays(datasets, fmt):
    from occflow_data.torch_adapters import read_batch

    ds = open_dataset(datasets[fmt])
    held = read_batch(ds, [3, 0], reuse=True)
    view = held["input_2d"][1, 4]  # a view keeps the held batch's array busy
    want_view = collate_samples([ds[0]])["input_2d"][0, 4].clone()
    held_ptr = held["input_2d"].data_ptr()
    del held
    ptrs = []
    for idx in ([6, 5], [0, 0], [5, 3], [1, 2], [6, 5]):  # each batch dropped before the next: its array returns
        got = read_batch(ds, idx, reuse=True)
        ref = collate_samples([ds[i] for i in idx])
        for k, v in ref.items():
            if torch.is_tensor(v):
                assert got[k].numpy().tobytes() == v.numpy().tobytes(), (idx, k)
        ptrs.append(got["input_2d"].data_ptr())
        del got
    assert torch.equal(view, want_view) and view.numpy().tobytes() == want_view.numpy().tobytes()
    assert held_ptr not in ptrs and len(set(ptrs)) == 1


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_packed_batches_become_the_dense_batch_in_to_device(datasets, fmt):
    from occflow_data.torch_adapters import PackedBatch, read_batch, to_device

    ds = open_dataset(datasets[fmt])
    dense = read_batch(ds, [5, 2, 6])
    packed = read_batch(ds, [5, 2, 6], packed=True)
    p = packed["input_2d"]
    assert isinstance(p, PackedBatch) and p.shape == (3, 98, *dense["input_2d"].shape[2:])
    nonzero = [int(dense["input_2d"][b].count_nonzero()) for b in range(3)]
    # entries are the non-zero values (plus the zeros of partly zero tuples in `sparse` groups, e.g. lane direction)
    assert all(c >= n for c, n in zip(p.counts.tolist(), nonzero)) and int(p.values.count_nonzero()) == sum(nonzero)
    assert p.index.dtype == torch.int32 and p.values.dtype == torch.float32
    assert p.index.numel() < dense["input_2d"].numel() // 10
    moved = to_device(packed, "cpu")
    assert set(moved) == set(dense)
    assert p.dense_torch().numpy().tobytes() == dense["input_2d"].numpy().tobytes()  # the device-generic path
    for k, v in dense.items():
        if torch.is_tensor(v):
            assert torch.is_tensor(moved[k]) and moved[k].dtype == v.dtype and moved[k].shape == v.shape, k
            assert moved[k].numpy().tobytes() == v.numpy().tobytes(), k
    # Through DataLoader workers (entries in shared memory), and from the map-style view with the collate.
    stream = ShardBatchStream(datasets[fmt], batch_size=2, seed=1, epoch=0, packed=True)
    for batch in DataLoader(stream, batch_size=None, num_workers=2):
        assert isinstance(batch["input_2d"], PackedBatch)
        ref = read_batch(ds, stream.plan.batch(batch["_batch_index"]))
        assert to_device(batch, "cpu")["input_2d"].numpy().tobytes() == ref["input_2d"].numpy().tobytes()
    loader = DataLoader(ShardDataset(datasets[fmt], packed=True), batch_size=2, collate_fn=collate_samples)
    first = next(iter(loader))
    assert to_device(first, "cpu")["input_2d"].numpy().tobytes() == read_batch(ds, [0, 1])["input_2d"].numpy().tobytes()


def test_packed_batches_of_different_shapes_are_refused():
    from occflow_data.format.packed_arrays import PackedRaster

    a = PackedRaster((2, 3), np.dtype(np.float32), np.array([1], np.int32), np.ones(1, np.float32))
    b = PackedRaster((3, 3), np.dtype(np.float32), np.array([1], np.int32), np.ones(1, np.float32))
    assert collate_samples([{"x": a}, {"x": a}])["x"].dense().tolist() == [[[0, 1, 0], [0, 0, 0]]] * 2
    with pytest.raises(ValueError, match="x: sample 1 is float32"):
        collate_samples([{"x": a}, {"x": b}])


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_packed_voxels_become_the_collated_3d_input(datasets, fmt):
    from occflow_data.torch_adapters import PackedVoxelBatch, read_batch, to_device

    ds = open_dataset(datasets[fmt])
    dense = read_batch(ds, [4, 1, 6])
    packed = read_batch(ds, [4, 1, 6], packed=True)
    v = packed["input_3d"]
    assert isinstance(v, PackedVoxelBatch) and "input_3d_coords" not in packed
    assert v.counts.tolist() == [len(ds[i]["input_3d_coords"]) for i in (4, 1, 6)]
    assert v.index.dtype == torch.int32 and v.codes.dtype == torch.uint8
    moved = to_device(packed, "cpu")
    on_gpu = v.dense_torch()  # the device-generic path, run here on the CPU
    for k in ("input_3d_coords", "input_3d_feats"):
        assert moved[k].dtype == dense[k].dtype and torch.equal(moved[k], dense[k]), k
        assert on_gpu[k].dtype == dense[k].dtype and torch.equal(on_gpu[k], dense[k]), k
    stream = ShardBatchStream(datasets[fmt], batch_size=2, seed=2, epoch=0, packed=True)
    for batch in DataLoader(stream, batch_size=None, num_workers=2):
        ref = read_batch(ds, stream.plan.batch(batch["_batch_index"]))
        assert torch.equal(to_device(batch, "cpu")["input_3d_coords"], ref["input_3d_coords"])


def test_a_batch_mixing_packed_and_plain_3d_inputs_collates_plain(datasets):
    from occflow_data.format.packed_arrays import PackedVoxels

    ds = open_dataset(datasets["zarr"], columns=["scenario_id", "input_3d_coords", "input_3d_feats"])
    a, b = ds.get(2, packed=True), ds[3]  # as within one packed batch when sample 3's 3D input is a voxel table
    assert isinstance(a["input_3d"], PackedVoxels)
    got = collate_samples([a, b])
    ref = collate_samples([ds[2], b])
    assert "input_3d" not in got
    assert torch.equal(got["input_3d_coords"], ref["input_3d_coords"]) and torch.equal(
        got["input_3d_feats"], ref["input_3d_feats"]
    )


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_channel_selection_in_the_stream_and_the_map_view(datasets, fmt):
    """hope-train without enriched inputs: only the selected channel groups are read; the 98-channel layout is kept
    with zero_others, or the selected channels alone."""
    from occflow_data.torch_adapters import read_batch, to_device

    channels = list(range(22)) + [69]  # occupancy and road_all: what HOPE reads without enriched inputs
    full = read_batch(open_dataset(datasets[fmt]), [0, 1])["input_2d"]
    want = torch.zeros_like(full)  # (not full * mask: a negative value times 0 is -0.0)
    want[:, channels] = full[:, channels]
    stream = ShardBatchStream(datasets[fmt], batch_size=2, seed=1, epoch=0, shuffle=False, packed=True,
                              channels=channels, zero_others=True)
    batch = to_device(next(iter(DataLoader(stream, batch_size=None, num_workers=1))), "cpu")
    assert batch["input_2d"].shape == full.shape and batch["input_2d"].numpy().tobytes() == want.numpy().tobytes()
    only = ShardDataset(datasets[fmt], channels="occupancy")[1]["input_2d"]
    assert only.shape == (22, *full.shape[2:]) and only.tobytes() == full[1, :22].numpy().tobytes()
    dense = read_batch(open_dataset(datasets[fmt], channels=[65, 0]), [0, 1])["input_2d"]
    assert dense.shape == (2, 2, *full.shape[2:]) and torch.equal(dense, full[:, [65, 0]])
