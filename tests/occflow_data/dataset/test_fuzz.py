"""Mutation fuzz of the decoders: real blobs of every codec, mutated by structure (occflow_testing.mutations), through
every door (the webdataset handler, Dataset-style decodes against a dataset's shapes, the zarr codec), and whole
shards rewritten with mutated members (Dataset, validate, inspect, plain zarr, plain webdataset, open_webdataset).

Each decode may only succeed or raise the documented BlobError family raised by a check (never another type, never
one the doors' last resort had to catch), within MEM_FACTOR x the bytes of the array the schema allows plus
MEM_SLACK of traced allocation and CPU_LIMIT_S of CPU. Seeded and bounded: a few seconds each. The corpus of what
earlier runs found (tests/fixtures/hostile_blobs) replays in test_hostile_corpus.py; a bigger seeded run is
benchmarks/hostile_decode.py.
"""

from __future__ import annotations

import shutil
import tracemalloc

import pytest

from occflow_testing import fuzz
from occflow_testing.hostile import real_blobs, rewrite_dataset
from occflow_testing.mutations import Mutator

MUTANTS_PER_BLOB = 8  # x 21 blobs x 6 doors: ~1,000 decodes, a few seconds


@pytest.fixture(scope="module")
def blobs() -> dict[str, dict[str, bytes]]:
    return {src: {n: b for n, b in members.items() if n.endswith(".ofb")} for src, members in real_blobs(0).items()}


def _report(bad: list) -> str:
    return "\n".join(f"{o.door} {o.member} [{o.what}]: {o.result} {o.error} peak {o.peak >> 20} MiB of "
                     f"{o.limit >> 20}, {o.cpu:.2f} s" for o in bad[:20])


@pytest.mark.parametrize("source", ["compact", "dense", "arbitrary"])
def test_mutated_blobs_are_refused_as_blob_errors_within_budget(blobs, source):
    got = fuzz.fuzz(blobs[source], range(1), MUTANTS_PER_BLOB)
    assert len(got) == MUTANTS_PER_BLOB * len(blobs[source]) * len(fuzz.doors())
    bad = [o for o in got if o.bad]
    assert not bad, _report(bad)
    # the mutations reach past the container: some decode, many are refused by the codecs' own checks
    results = {o.result for o in got}
    assert {"ok", "refused"} <= results, results
    assert sum("group" in o.error or "part" in o.error or "plane" in o.error for o in got) > 20


def test_every_real_blob_decodes_through_every_door(blobs):
    tracemalloc.start()
    try:
        for source, members in blobs.items():
            for name, blob in members.items():
                for door, decode in fuzz.doors().items():
                    o = fuzz.run_one(door, decode, name, blob)
                    zarr_only_3d = door.startswith("zarr") and source == "arbitrary" and name == "input_3d.ofb"
                    assert o.result == ("refused" if zarr_only_3d else "ok"), (source, name, door, o.error)
                    assert o.peak <= o.limit and o.cpu < fuzz.CPU_LIMIT_S, (source, name, door, o)
    finally:
        tracemalloc.stop()


# -- whole shards -----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_datasets(tmp_path_factory, builders) -> dict:
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.schema import CHALLENGE
    from occflow_data.synth import generate_scenario

    samples = [rasterize_compact(generate_scenario(1, i), CHALLENGE) for i in range(2)]
    root = tmp_path_factory.mktemp("fuzz")
    return {fmt: builders.write_dataset(root / fmt, fmt, samples, per_shard=2) for fmt in ("zarr", "webdataset")}


def _shard_doors(root, fmt):
    """Door name -> a function reading the whole dataset at `root` that way."""
    import glob

    from occflow_data.storage import open_webdataset
    from occflow_data.dataset import open_dataset, validate_dataset
    from occflow_data.dataset.inspect import summarize

    def dataset(packed=False):
        ds = open_dataset(root)
        for i in range(len(ds)):
            ds.get(i, packed=packed)

    out = {"dataset": dataset, "packed": lambda: dataset(True),
           "inspect": lambda: summarize(root, stats=True), "validate": lambda: validate_dataset(root)}
    if fmt == "zarr":
        import zarr

        def plain_zarr():
            for shard in sorted(glob.glob(str(root / "shards" / "*.zarr"))):
                g = zarr.open_group(shard, mode="r")
                for key in ("input_2d", "input_3d", "gt_vehicles_flow", "gt_vehicles_observed_occupancy",
                            "gt_vehicles_occluded_occupancy", "gt_vehicles_flow_origin_occupancy"):
                    g[key][:]
                g["input_2d"][:, 0:22]

        out["plain_zarr"] = plain_zarr
    else:
        import webdataset as wds

        from occflow_data.storage import occflow_decoder

        urls = sorted(glob.glob(str(root / "shards" / "*.tar")))
        out["plain_webdataset"] = lambda: list(
            wds.WebDataset(urls, shardshuffle=False).decode(occflow_decoder, pre=[], post=[]))
        out["open_webdataset"] = lambda: list(open_webdataset(urls, metadata=root))
    return out


def _plain_cause(e: BaseException) -> BaseException:
    """The error below webdataset's DecodingError wrapper (webdataset wraps every handler's exception)."""
    while type(e).__name__ == "DecodingError" and e.__cause__ is not None:
        e = e.__cause__
    return e


SHARD_MUTANTS = 8  # per format: ~0.5 s of CPU each (a dataset rewritten, then read through every door)


@pytest.mark.parametrize("fmt", ["zarr", "webdataset"])
def test_shards_with_mutated_members_are_refused_at_every_door(small_datasets, tmp_path, fmt):
    """Whole datasets an attacker rewrote (manifest and checksums consistent), read every way a user reads them:
    each door either reads the sample or raises the BlobError family (webdataset: its DecodingError around
    one), in bounded CPU; where Dataset refuses a sample, validate reports a fault and inspect fails. (Memory is
    the blob doors' test above: the same decoders.)"""
    import time

    from occflow_data.dataset import read_manifest
    from occflow_data.format.blob import BlobError
    from occflow_data.storage.shard import iter_shard_members

    src = small_datasets[fmt]
    names = [n for n in read_manifest(src)["member_names"][0].as_py() if n.endswith(".ofb")]
    originals = dict(next(iter_shard_members(src / read_manifest(src)["shard"][0].as_py()))[1])
    mutator = Mutator(27)
    refused = 0
    for k in range(SHARD_MUTANTS):
        name = names[k % len(names)]
        mutant, what = mutator.mutate(bytes(originals[name]))
        root = tmp_path / f"m{k}"
        shutil.copytree(src, root)
        rewrite_dataset(root, {(0, name): mutant})
        outcomes = {}
        for door, read in _shard_doors(root, fmt).items():
            t0 = time.process_time()
            try:
                outcomes[door] = read()
            except Exception as e:
                cause = _plain_cause(e)
                assert isinstance(cause, BlobError), (k, what, door, repr(e))
                assert fuzz._classify(cause) == "refused", (k, what, door, repr(cause), repr(cause.__cause__))
                outcomes[door] = cause
            assert time.process_time() - t0 < 4 * fuzz.CPU_LIMIT_S, (k, what, door)
        if isinstance(outcomes["dataset"], BlobError):
            refused += 1
            assert not outcomes["validate"].ok, (k, what, "validate found nothing although Dataset refused it")
            assert isinstance(outcomes["inspect"], BlobError), (k, what, outcomes["inspect"])
    assert refused >= 2, refused


def test_plain_webdataset_wraps_a_blob_error(small_datasets, tmp_path):
    """webdataset wraps a handler's exception in its DecodingError: the BlobError is its __cause__."""
    import glob

    import webdataset as wds

    from occflow_data.storage import occflow_decoder
    from occflow_data.dataset import read_manifest
    from occflow_data.format.blob import BlobError

    root = tmp_path / "ds"
    shutil.copytree(small_datasets["webdataset"], root)
    name = "input_2d.ofb"
    assert name in read_manifest(root)["member_names"][0].as_py()
    rewrite_dataset(root, {(0, name): b"OFB2" + b"\x00" * 4})
    urls = sorted(glob.glob(str(root / "shards" / "*.tar")))
    with pytest.raises(Exception) as e:
        list(wds.WebDataset(urls, shardshuffle=False).decode(occflow_decoder, pre=[], post=[]))
    assert isinstance(_plain_cause(e.value), BlobError), repr(e.value)
