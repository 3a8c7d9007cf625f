"""Loader throughput: samples/s decoded from shards into torch tensors, in-process and with DataLoader workers.

Writes a dataset of synthetic scenes at the given grid preset (paper by default: 98 x 768 x 768 inputs) in each
shard format, then times `ShardBatchStream` (the hope-train loader: rank/worker split, collate with [N, 4] sparse
coords) through a torch DataLoader with 0 and 2 workers, in two modes:

- `dense`: every key a dense tensor (input_2d [B, 98, 768, 768] float32, 231 MB per sample) made by the loader;
- `packed`: input_2d and the ground truth as `PackedBatch`es (their non-zero entries) and the 3D input as a
  `PackedVoxelBatch` (voxel codes), what hope-train streams; the consumer makes them the SPEC arrays with
  `to_device` on its device. The cost of doing that on the CPU is timed separately
  (`densify_cpu_ms_per_sample`); on a GPU it is a few index and gather kernels on the device.

Each run reports wall-clock samples/s and, because other jobs may share the machine, the CPU time of all processes
(main and workers, getrusage) per sample. Target: >= 10 samples/s per core.

    .venv/bin/python -m benchmarks.loader --samples 24 --workers 0 2
    .venv/bin/python -m benchmarks.loader --records ../shared/data/womd/*.tfrecord --repeat 24
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from torch.utils.data import DataLoader

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.compact import rasterize_compact
from occflow_data.schema import get_grid
from occflow_data.dataset import write_dataset
from occflow_data.synth import generate_scenarios
from occflow_data.torch_adapters import ShardBatchStream


def write_benchmark_dataset(out: Path, fmt: str, grid: str, samples: list[dict], per_shard: int) -> Path:
    """Shards of `per_shard` samples, manifest and metadata, as the rasterize pipeline writes them."""
    return write_dataset(out, fmt, samples, get_grid(grid), RasterConfig().to_metadata(), per_shard, "bench")


def _cpu_seconds() -> float:
    """CPU time of this process and of its reaped children (DataLoader workers are joined after each epoch)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def time_loader(root: Path, workers: int, batch_size: int, epochs: int, packed: bool = False) -> dict:
    """samples/s over `epochs` passes (the first batch, worker start-up included, is timed separately)."""
    n = 0
    cpu0 = _cpu_seconds()
    t0 = time.perf_counter()
    first = None
    for epoch in range(epochs):
        stream = ShardBatchStream(root, batch_size=batch_size, seed=0, epoch=epoch, packed=packed,
                                  reuse_batches=True)  # (used only without workers: the training process)
        loader = DataLoader(stream, batch_size=None, num_workers=workers, prefetch_factor=2 if workers else None)
        for batch in loader:
            if first is None:
                first = time.perf_counter() - t0
                t_steady, n_steady = time.perf_counter(), 0
            n += len(batch["scenario_id"])
            n_steady += len(batch["scenario_id"])
    total = time.perf_counter() - t0
    steady = time.perf_counter() - t_steady
    cpu = _cpu_seconds() - cpu0
    n_steady -= batch_size  # the first batch is not in the steady window
    return {
        "mode": "packed" if packed else "dense",
        "workers": workers,
        "samples": n,
        "seconds": round(total, 3),
        "samples_per_s": round(n / total, 2),
        "steady_samples_per_s": round(n_steady / steady, 2) if steady > 0 and n_steady > 0 else None,
        "first_batch_s": round(first, 3),
        "cpu_ms_per_sample": round(cpu / n * 1e3, 1),
    }


def time_densify(root: Path, batch_size: int) -> float:
    """ms per sample of making a packed batch dense on the CPU (`to_device(batch, "cpu")`)."""
    from occflow_data.dataset import open_dataset
    from occflow_data.torch_adapters import read_batch, to_device

    ds = open_dataset(root)
    batches = [read_batch(ds, range(i, i + batch_size), packed=True)
               for i in range(0, min(len(ds), 16) - batch_size + 1, batch_size)]
    to_device(batches[0], "cpu")
    t = time.perf_counter()
    for b in batches:
        to_device(b, "cpu")
    return round((time.perf_counter() - t) / (len(batches) * batch_size) * 1e3, 1)


def time_decode_only(root: Path) -> float:
    """samples/s of storage random access alone (numpy arrays, no tensors, no collate)."""
    from occflow_data.dataset import open_dataset

    ds = open_dataset(root)
    ds[0]
    t = time.perf_counter()
    for i in range(len(ds)):
        ds[i]
    return round(len(ds) / (time.perf_counter() - t), 2)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", default="paper", choices=["paper", "challenge"])
    p.add_argument("--samples", type=int, default=24, help="synthetic scenes in the dataset")
    p.add_argument(
        "--records",
        nargs="+",
        metavar="FILE",
        help="use the scenes of these WOMD record files instead of synthetic ones (e.g. ../shared/data/womd/*)",
    )
    p.add_argument("--per-shard", type=int, default=8)
    p.add_argument("--repeat", type=int, default=4,
                   help="write the scenes this many times, so an epoch (and its worker start-up) spans more samples")
    p.add_argument("--batch-size", type=int, default=2)
    p.add_argument("--epochs", type=int, default=2, help="passes over the dataset per measurement")
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    p.add_argument("--formats", nargs="+", default=["zarr", "webdataset"])
    p.add_argument("--modes", nargs="+", default=["dense", "packed"], choices=["dense", "packed"])
    p.add_argument("--dir", help="where to write the datasets (default: a temporary directory, removed after)")
    args = p.parse_args()

    work = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="occflow-loader-bench-"))
    try:
        t = time.perf_counter()
        if args.records:
            from occflow_data.readers.womd import read_scenarios

            scenes = [sc for f in args.records for sc in read_scenarios(f)]
            args.samples = len(scenes)
        else:
            scenes = generate_scenarios(args.samples, seed=0)
        samples = [rasterize_compact(s, get_grid(args.grid)) for s in scenes]  # encoded as the CLI writes them
        raster_s = time.perf_counter() - t
        results = {"grid": args.grid, "batch_size": args.batch_size, "cpu_count": os.cpu_count(),
                   "source": "records" if args.records else "synthetic",
                   "scenes": args.samples, "samples_per_epoch": args.samples * args.repeat, "epochs": args.epochs,
                   "loadavg_start": os.getloadavg(),
                   "rasterize_s_per_sample": round(raster_s / args.samples, 3), "formats": {}}
        roots = {fmt: write_benchmark_dataset(work / fmt, fmt, args.grid, samples * args.repeat, args.per_shard)
                 for fmt in args.formats}
        del samples  # a forked worker would copy the page tables of these gigabytes at every start
        gc.collect()
        for fmt, root in roots.items():
            size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) // args.repeat
            runs = [time_loader(root, w, args.batch_size, args.epochs, packed=mode == "packed")
                    for mode in args.modes for w in args.workers]
            for r in runs:
                r["samples_per_s_per_core"] = round(r["samples_per_s"] / max(1, r["workers"]), 2)
            results["formats"][fmt] = {"bytes_per_sample": size // args.samples,
                                       "decode_only_samples_per_s": time_decode_only(root),
                                       "densify_cpu_ms_per_sample": time_densify(root, args.batch_size), "runs": runs}
        results["loadavg_end"] = os.getloadavg()
        print(json.dumps(results, indent=2))
    finally:
        if not args.dir:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
