"""Plain zarr (and xarray, dask) against occflow's own reader on the same zarr shards of real scenes.

Input: the two real WOMD records (../shared/data/womd), each repeated --copies times with distinct scenario ids
(benchmarks/end_to_end.py's copies), rasterized by the CLI at the paper preset into zarr shards of --copies
samples (one shard per record format). Then, CPU time of this process (all its threads) per sample, the best of
--repeats passes over the shards:

- occflow: `open_dataset(ds)[i]` (every key) and `open_dataset(ds, columns=["input_2d"])[i]`;
- plain zarr: `zarr.open_group(shard)["input_2d"][i]`, a batch `x[0:4]` (per sample), a channel group
  `x[i, 0:22]` (the vehicle occupancy), and the same whole-sample read under zarr's opt-in FusedCodecPipeline
  where this zarr has it (3.3+);
- xarray (`xr.open_zarr(shard)["input_2d"][i].values`) and dask (`da.from_zarr(x)[i].compute()`), where
  installed;
- the diagnosis: the occflow codec's decode of the chunk bytes alone (`decode_chunk`, what zarr calls), zarr's
  work around it (a copy of the decoded chunk into the output array it allocated), and what touching every page
  of occflow's lazily zeroed result costs (a fair comparison for a user who then reads all of it), plus a cProfile
  of plain zarr's `x[i]` (top functions by own time) with --profile;
- the floor of any dense read through zarr's API (an output array it allocates and one copy into it), and the
  layout before (input_2d in one zarr shard file with the sharding codec) rebuilt from the same blobs.

    .venv/bin/python -m benchmarks.plain_zarr [--copies 8] [--repeats 3] [--profile] [--json F]
    # the same under the newest zarr: a Python 3.12+ venv with occflow, xarray and dask installed
    ~/venvs/py313/bin/python -m benchmarks.plain_zarr
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CLI = Path(sys.executable).with_name("occflow-data")


def _cpu() -> float:
    return time.process_time()


def per_sample(fn, n_items: int, samples_per_item: int, repeats: int) -> float:
    """Best-of-`repeats` CPU ms per sample of calling fn(k) for k in range(n_items)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = _cpu()
        for k in range(n_items):
            out = fn(k)
            del out
        best = min(best, (_cpu() - t0) / (n_items * samples_per_item))
    return best * 1e3


def build(work: Path, copies: int) -> tuple[Path, list[Path]]:
    """The dataset of real-scene copies at the paper preset, zarr, one shard per record file."""
    from benchmarks.end_to_end import make_copies

    inputs = make_copies(work / "records", copies)
    ds = work / "ds"
    subprocess.run([str(CLI), "-q", "rasterize", *map(str, inputs), "--out", str(ds), "--format", "zarr", "--grid",
                    "paper", "--samples-per-shard", str(copies)], check=True, env={**os.environ,
                                                                                  "OMP_NUM_THREADS": "1"})
    return ds, sorted((ds / "shards").glob("*.zarr"))


def _fused_pipeline():
    """zarr's config context for the opt-in FusedCodecPipeline (zarr 3.3+), or None."""
    import zarr

    try:
        from zarr.core.codec_pipeline import FusedCodecPipeline  # noqa: F401
    except ImportError:
        return None
    return zarr.config.set({"codec_pipeline.path": "zarr.core.codec_pipeline.FusedCodecPipeline"})


def sample_blobs(shard: Path, n: int) -> list[bytes]:
    """input_2d's blob of each sample of `shard` (one chunk file per sample)."""
    return [(shard / "input_2d" / "c" / str(i) / "0" / "0" / "0").read_bytes() for i in range(n)]


def sharded_copy(shard: Path, out: Path, n: int):
    """input_2d of `shard` rewritten as one zarr shard file of all samples (the layout before per-sample chunks,
    the same blobs), opened with plain zarr."""
    import zarr

    from occflow_data.storage.crc32c import crc32c

    blobs = sample_blobs(shard, n)
    offsets = np.cumsum([0] + [len(b) for b in blobs])[:-1]
    index = np.stack([offsets, [len(b) for b in blobs]], axis=1).astype("<u8").tobytes()
    doc = json.loads((shard / "input_2d" / "zarr.json").read_text())
    doc["codecs"] = [{"name": "sharding_indexed", "configuration": {
        "chunk_shape": doc["chunk_grid"]["configuration"]["chunk_shape"], "codecs": doc["codecs"],
        "index_codecs": [{"name": "bytes", "configuration": {"endian": "little"}}, {"name": "crc32c"}],
        "index_location": "end"}}]
    doc["chunk_grid"]["configuration"]["chunk_shape"] = doc["shape"]
    group = out / shard.name
    (group / "input_2d" / "c" / "0" / "0" / "0").mkdir(parents=True)
    (group / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}))
    (group / "input_2d" / "zarr.json").write_text(json.dumps(doc))
    (group / "input_2d" / "c" / "0" / "0" / "0" / "0").write_bytes(
        b"".join(blobs) + index + crc32c(index).to_bytes(4, "little"))
    return zarr.open_group(str(group), mode="r")["input_2d"]


def measure(ds: Path, shards: list[Path], copies: int, repeats: int, work: Path) -> dict:
    import zarr

    from occflow_data.dataset import open_dataset
    from occflow_data.format.zarr_codec import decode_chunk
    from occflow_data.memory import lazy_zeros

    n = copies
    res: dict = {}
    full = open_dataset(ds)
    only = open_dataset(ds, columns=["input_2d"])
    total = len(full)
    res["occflow open_dataset[i], every key"] = per_sample(lambda k: full[k], total, 1, repeats)
    res["occflow open_dataset(columns=[input_2d])[i]"] = per_sample(lambda k: only[k], total, 1, repeats)
    res["  + touching every page of input_2d (x.sum())"] = per_sample(lambda k: only[k]["input_2d"].sum(), total, 1,
                                                                      repeats)
    arrays = [zarr.open_group(str(s), mode="r")["input_2d"] for s in shards]
    pairs = [(a, i) for a in arrays for i in range(n)]
    res["plain zarr x[i]"] = per_sample(lambda k: pairs[k][0][pairs[k][1]], len(pairs), 1, repeats)
    res["plain zarr x[i], opening the group each time"] = per_sample(
        lambda k: zarr.open_group(str(shards[k // n]), mode="r")["input_2d"][k % n], len(pairs), 1, repeats)
    groups = [zarr.open_group(str(s), mode="r") for s in shards]
    keys = [k for k in groups[0].array_keys() if k != "channel"]
    res["plain zarr, every array of a sample (g[key][i] for each key)"] = per_sample(
        lambda k: {key: groups[k // n][key][k % n] for key in keys}, len(pairs), 1, repeats)
    batches = [(a, j) for a in arrays for j in range(0, n - 3, 4)]
    res["plain zarr x[j:j+4], per sample"] = per_sample(lambda k: batches[k][0][batches[k][1]:batches[k][1] + 4],
                                                        len(batches), 4, repeats)
    res["plain zarr x[i, 0:22] (vehicle occupancy)"] = per_sample(lambda k: pairs[k][0][pairs[k][1], 0:22],
                                                                  len(pairs), 1, repeats)
    fused = _fused_pipeline()
    if fused is not None:
        with fused:
            farrays = [zarr.open_group(str(s), mode="r")["input_2d"] for s in shards]
            fpairs = [(a, i) for a in farrays for i in range(n)]
            res["plain zarr x[i], FusedCodecPipeline"] = per_sample(lambda k: fpairs[k][0][fpairs[k][1]],
                                                                   len(fpairs), 1, repeats)
            res["plain zarr x[j:j+4], FusedCodecPipeline, per sample"] = per_sample(
                lambda k: farrays[k // 2][(k % 2) * 4:(k % 2) * 4 + 4], len(farrays) * (n // 4), 4, repeats)
    try:
        import xarray as xr

        xds = [xr.open_zarr(str(s), consolidated=False) for s in shards]
        res["xarray open_zarr(shard).input_2d[i].values"] = per_sample(
            lambda k: xds[k // n]["input_2d"][k % n].values, len(pairs), 1, repeats)
    except ImportError:
        res["xarray"] = None
    try:
        import dask
        import dask.array as da

        dx = [da.from_zarr(a) for a in arrays]
        with dask.config.set(scheduler="synchronous"):
            res["dask from_zarr(x)[i].compute() (synchronous)"] = per_sample(
                lambda k: dx[k // n][k % n].compute(), len(pairs), 1, repeats)
        res["dask from_zarr(x)[i].compute() (threads)"] = per_sample(lambda k: dx[k // n][k % n].compute(),
                                                                     len(pairs), 1, repeats)
    except ImportError:
        res["dask"] = None

    # The diagnosis: the codec alone, and the copy zarr adds around it.
    a = arrays[0]
    blobs = sample_blobs(shards[0], n)
    shape, dtype = (1, *a.shape[1:]), a.dtype
    res["occflow codec decode_chunk(blob) alone"] = per_sample(lambda k: decode_chunk(blobs[k], shape, dtype), n, 1,
                                                               repeats)
    res["  + touching every page of the result"] = per_sample(lambda k: decode_chunk(blobs[k], shape, dtype).sum(), n,
                                                              1, repeats)

    def zarr_like(k):  # decode, then what zarr does with it: an output array, and the chunk copied into it
        chunk = decode_chunk(blobs[k], shape, dtype)
        out = np.empty(shape[1:], dtype)
        out[...] = chunk[0]
        return out

    res["  + np.empty output + copy of the chunk into it (zarr's part)"] = per_sample(zarr_like, n, 1, repeats)
    zero_source = lazy_zeros(shape[1:], dtype)  # what a decoded sample mostly is: the kernel's zero page
    res["the floor: np.empty(98x768x768 f32) + one copy of a lazily zeroed sample into it"] = per_sample(
        lambda k: np.copyto(np.empty(shape[1:], dtype), zero_source), 2, 1, repeats)
    res["the same output in float16 (half the bytes), for scale"] = per_sample(
        lambda k: np.copyto(np.empty(shape[1:], np.float16), lazy_zeros(shape[1:], np.float16)), 2, 1, repeats)
    # The layout before (input_2d in one zarr shard file, the same blobs): zarr copies each chunk twice there.
    sharded = [sharded_copy(s, work / "sharded", n) for s in shards]
    spairs = [(u, i) for u in sharded for i in range(n)]
    res["the layout before (input_2d sharded, the same blobs): plain zarr x[i]"] = per_sample(
        lambda k: spairs[k][0][spairs[k][1]], len(spairs), 1, repeats)
    res["the layout before: plain zarr x[j:j+4], per sample"] = per_sample(
        lambda k: sharded[k // (n // 4)][(k % (n // 4)) * 4:(k % (n // 4)) * 4 + 4], len(sharded) * (n // 4),
        4, repeats)
    assert np.array_equal(sharded[0][1], arrays[0][1]), "the sharded copy must hold the same sample"
    nnz = [int(np.count_nonzero(only[k]["input_2d"])) for k in range(total)]
    res["input_2d non-zero share"] = float(np.mean(nnz)) / float(np.prod(a.shape[1:]))
    return res


def profile(shards: list[Path], copies: int, top: int = 18) -> str:
    import zarr

    x = zarr.open_group(str(shards[0]), mode="r")["input_2d"]
    x[0]
    prof = cProfile.Profile()
    prof.enable()
    for i in range(copies):
        x[i]
    prof.disable()
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(top)
    return s.getvalue()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=8, help="copies of each real record = samples per shard (>= 4)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of plain zarr's x[i]")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    import zarr

    work = Path(tempfile.mkdtemp(prefix="plain_zarr_"))
    try:
        ds, shards = build(work, args.copies)
        res = measure(ds, shards, args.copies, args.repeats, work)
        info = {"zarr": zarr.__version__, "numpy": np.__version__, "python": sys.version.split()[0],
                "loadavg": os.getloadavg(), "samples": 2 * args.copies}
        print(json.dumps(info))
        for k, v in res.items():
            print(f"{k:72s} {'-' if v is None else (f'{v:.4f}' if v < 1 else f'{v:7.1f} ms')}")
        if args.profile:
            print(profile(shards, args.copies))
        if args.json:
            args.json.write_text(json.dumps({"info": info, "cpu_ms_per_sample": res}, indent=1) + "\n")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
