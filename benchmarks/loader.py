"""Loader throughput: samples/s decoded from shards into torch tensors, in-process and with DataLoader workers.

Writes a dataset of synthetic scenes at the given grid preset (paper by default: 98 x 768 x 768 inputs) in each
shard format, then times `ShardBatchStream` (the hope-train loader: rank/worker split, collate with [N, 4] sparse
coords) through a torch DataLoader with 0 and 2 workers. Target: >= 10 samples/s per core.

    .venv/bin/python -m benchmarks.loader --samples 24 --workers 0 2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from torch.utils.data import DataLoader

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema import get_grid
from occflow_data.storage import write_dataset
from occflow_data.synth import generate_scenarios
from occflow_data.torch_adapters import ShardBatchStream


def write_benchmark_dataset(out: Path, fmt: str, grid: str, samples: list[dict], per_shard: int) -> Path:
    """Shards of `per_shard` samples, manifest and metadata, as the rasterize pipeline writes them."""
    return write_dataset(out, fmt, samples, get_grid(grid), RasterConfig().to_metadata(), per_shard, "bench")


def time_loader(root: Path, workers: int, batch_size: int, epochs: int) -> dict:
    """samples/s over `epochs` passes (the first batch, worker start-up included, is timed separately)."""
    n = 0
    t0 = time.perf_counter()
    first = None
    for epoch in range(epochs):
        stream = ShardBatchStream(root, batch_size=batch_size, seed=0, epoch=epoch)
        loader = DataLoader(stream, batch_size=None, num_workers=workers, prefetch_factor=2 if workers else None)
        for batch in loader:
            if first is None:
                first = time.perf_counter() - t0
                t_steady, n_steady = time.perf_counter(), 0
            n += len(batch["scenario_id"])
            n_steady += len(batch["scenario_id"])
    total = time.perf_counter() - t0
    steady = time.perf_counter() - t_steady
    n_steady -= batch_size  # the first batch is not in the steady window
    return {
        "workers": workers,
        "samples": n,
        "seconds": round(total, 3),
        "samples_per_s": round(n / total, 2),
        "steady_samples_per_s": round(n_steady / steady, 2) if steady > 0 and n_steady > 0 else None,
        "first_batch_s": round(first, 3),
    }


def time_decode_only(root: Path) -> float:
    """samples/s of storage random access alone (numpy arrays, no tensors, no collate)."""
    from occflow_data.storage import open_dataset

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
    p.add_argument("--per-shard", type=int, default=8)
    p.add_argument("--batch-size", type=int, default=2)
    p.add_argument("--epochs", type=int, default=2, help="passes over the dataset per measurement")
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    p.add_argument("--formats", nargs="+", default=["zarr", "webdataset"])
    p.add_argument("--dir", help="where to write the datasets (default: a temporary directory, removed after)")
    args = p.parse_args()

    work = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="occflow-loader-bench-"))
    try:
        t = time.perf_counter()
        samples = [rasterize_sample(s, get_grid(args.grid)) for s in generate_scenarios(args.samples, seed=0)]
        raster_s = time.perf_counter() - t
        results = {"grid": args.grid, "batch_size": args.batch_size, "cpu_count": os.cpu_count(),
                   "rasterize_s_per_sample": round(raster_s / args.samples, 3), "formats": {}}
        for fmt in args.formats:
            root = write_benchmark_dataset(work / fmt, fmt, args.grid, samples, args.per_shard)
            size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
            runs = [time_loader(root, w, args.batch_size, args.epochs) for w in args.workers]
            for r in runs:
                r["samples_per_s_per_core"] = round(r["samples_per_s"] / max(1, r["workers"]), 2)
            results["formats"][fmt] = {"bytes_per_sample": size // args.samples,
                                       "decode_only_samples_per_s": time_decode_only(root), "runs": runs}
        del samples
        print(json.dumps(results, indent=2))
    finally:
        if not args.dir:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
