"""Reused dense outputs (memory.OutputPool, opt-in): every read equals a fresh decode, a held array is never reused, and
no edit of a handed-out array can reach a later sample."""

from __future__ import annotations

import pickle
import threading
import weakref

import numpy as np
import pytest

from occflow_data.format.arrays import clear_written
from occflow_data.memory import OutputPool
from occflow_data.dataset import open_dataset


def _same(got: dict, expected: dict) -> None:
    for k, v in expected.items():
        if isinstance(v, np.ndarray):
            assert got[k].dtype == v.dtype and got[k].shape == v.shape and got[k].tobytes() == v.tobytes(), k


def test_reads_in_any_order_equal_the_samples(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, reuse_outputs=True)
    # alternate dense-looking and empty samples, so a reused array must lose every entry of the one before
    for i in [0, 3, 4, 0, 1, 1, 4, 2, 3, 0, 4]:
        _same(ds[i], challenge_samples[i])
    for got, expected in zip(ds, challenge_samples, strict=True):  # the previous sample held while decoding
        _same(got, expected)


def test_an_array_still_held_is_not_reused(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, reuse_outputs=True)
    first = ds[0]
    view = ds[1]["input_2d"][5]  # only a view of sample 1's array survives
    before = view.copy()
    held = [ds[i] for i in (2, 3, 4, 2, 0)]
    assert first["input_2d"].tobytes() == challenge_samples[0]["input_2d"].tobytes()
    assert np.array_equal(view, before) and view.tobytes() == challenge_samples[1]["input_2d"][5].tobytes()
    ids = {id(s["input_2d"]) for s in held} | {id(first["input_2d"])}
    assert len(ids) == len(held) + 1  # every held sample has its own array
    for s, i in zip(held, (2, 3, 4, 2, 0)):
        _same(s, challenge_samples[i])


def test_a_dropped_array_is_reused(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, reuse_outputs=True)
    a = ds[0]["input_2d"]
    kept = weakref.ref(a)
    del a
    assert ds[4]["input_2d"] is kept()  # the empty sample: no pixel of sample 0 may survive into it
    assert ds[4]["input_2d"].tobytes() == challenge_samples[4]["input_2d"].tobytes()
    got = [ds[2]["input_2d"], ds[3]["input_2d"]]  # two arrays per key: the first comes back
    assert any(g is kept() for g in got)
    assert got[0].tobytes() == challenge_samples[2]["input_2d"].tobytes()
    assert got[1].tobytes() == challenge_samples[3]["input_2d"].tobytes()
    del got
    ds.close()
    assert kept() is None  # close releases the pool


def test_channel_selections_and_given_buffers(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, channels="occupancy", reuse_outputs=True)
    for i in [1, 0, 1, 2]:
        assert ds[i]["input_2d"].tobytes() == challenge_samples[i]["input_2d"][:22].tobytes()
    full = open_dataset(dataset_dir, channels="occupancy", zero_others=True, reuse_outputs=True)
    for i in [2, 1]:
        want = np.zeros_like(challenge_samples[i]["input_2d"])
        want[:22] = challenge_samples[i]["input_2d"][:22]
        assert full[i]["input_2d"].tobytes() == want.tobytes()
    mine = np.zeros_like(challenge_samples[0]["input_2d"])
    got = open_dataset(dataset_dir, reuse_outputs=True).get(0, out={"input_2d": mine})
    assert got["input_2d"] is mine and mine.tobytes() == challenge_samples[0]["input_2d"].tobytes()


def test_the_pool_pickles_empty_and_hands_an_array_to_one_holder_at_a_time(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, reuse_outputs=True)
    first = ds[0]["input_2d"]
    clone = pickle.loads(pickle.dumps(ds))  # (what a DataLoader worker receives)
    got = clone[0]["input_2d"]
    assert got is not first and got.tobytes() == first.tobytes() == challenge_samples[0]["input_2d"].tobytes()

    pool = OutputPool()
    held = []
    barrier = threading.Barrier(6)

    def grab() -> None:
        barrier.wait()
        for _ in range(20):
            held.append(pool.take("k", (1 << 20,), np.uint8, clear_written)[0])

    threads = [threading.Thread(target=grab) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({id(a) for a in held}) == len(held) == 120  # every array still held: none handed out twice


def test_by_default_every_sample_has_fresh_arrays_a_user_may_edit(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir)
    a = ds[0]["input_2d"]
    a += 1.0  # a user normalizing in place
    kept = weakref.ref(a)
    del a
    b = ds[1]["input_2d"]
    assert b is not kept() and b.flags.writeable
    assert b.tobytes() == challenge_samples[1]["input_2d"].tobytes()


def test_reused_arrays_are_read_only_so_an_edit_cannot_leak_into_a_later_sample(dataset_dir, challenge_samples):
    ds = open_dataset(dataset_dir, reuse_outputs=True)
    a = ds[0]["input_2d"]
    with pytest.raises(ValueError, match="read-only"):
        a += 1.0
    edited = a.copy()  # what the docs say to do instead
    edited += 1.0
    kept = weakref.ref(a)
    del a
    b = ds[1]["input_2d"]
    assert b is kept() and not b.flags.writeable  # the same memory, handed out again ...
    assert b.tobytes() == challenge_samples[1]["input_2d"].tobytes()  # ... holding exactly sample 1
