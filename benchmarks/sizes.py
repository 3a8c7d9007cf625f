"""Bytes per sample of both shard formats and encode/decode times, on the real WOMD samples and synthetic ones.

    .venv/bin/python benchmarks/sizes.py [--synthetic N] [--grid paper|challenge] [--repeats R]

Prints one line per (source, format): encoded MB/sample, MB/sample on disk (shard files / samples), encode ms,
decode ms (decode_sample to new numpy arrays, and into zeroed rows of a batch buffer as the torch loader does;
wall median and CPU median), and samples/s of sequential iteration; then the load average. Round trips are
checked bit for bit on every sample.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from occflow_data.schema import get_grid
from occflow_data.storage import FORMATS, open_dataset, shard_suffix, write_dataset_metadata, write_manifest, write_shard
from occflow_data.storage.encoding import decode_sample, encode_sample
from occflow_data.storage.metadata import dataset_metadata

ROOT = Path(__file__).resolve().parents[1]
WOMD = ROOT / ".." / "shared" / "data" / "womd"


def real_samples(grid) -> list[dict]:
    from occflow_data.raster.sample import rasterize_sample
    from occflow_data.readers.womd import read_scenarios

    files = sorted(WOMD.glob("*.tfrecord")) if WOMD.is_dir() else []
    return [rasterize_sample(s, grid) for f in files for s in read_scenarios(f)]


def synthetic_samples(grid, n: int) -> list[dict]:
    spec = importlib.util.spec_from_file_location("b", ROOT / "tests" / "occflow_data" / "storage" / "_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return [mod.realistic_sample(grid, seed=i, num_agents=60) for i in range(n)]


def _check_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k, v in a.items():
        if isinstance(v, np.ndarray):
            assert v.dtype == b[k].dtype and v.shape == b[k].shape and v.tobytes() == b[k].tobytes(), k
        else:
            assert v == b[k], k


def _decode_ms(encoded: list[dict], repeats: int, into_rows: bool) -> tuple[float, float]:
    """Median wall and CPU ms of decode_sample (into zeroed rows of a 2-sample batch buffer when `into_rows`)."""
    wall, cpu = [], []
    for _ in range(repeats):
        for m in encoded:
            out = None
            if into_rows:
                shapes = {k: decode_sample(m, [k])[k] for k in ("input_2d",) if "input_2d.ofb" in m}
                out = {k: np.zeros((2, *v.shape), v.dtype)[1] for k, v in shapes.items()}
            t, c = time.perf_counter(), time.process_time()
            decode_sample(m, out=out)
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
    return float(np.median(wall)) * 1e3, float(np.median(cpu)) * 1e3


def measure(name: str, samples: list[dict], grid, repeats: int) -> None:
    t0 = time.perf_counter()
    encoded = [encode_sample(s) for s in samples]
    enc_ms = (time.perf_counter() - t0) / len(samples) * 1e3
    for s, m in zip(samples, encoded):
        _check_same(s, decode_sample(m))
    dec_wall, dec_cpu = _decode_ms(encoded, repeats, into_rows=False)
    row_wall, row_cpu = _decode_ms(encoded, repeats, into_rows=True)
    mb = np.mean([sum(map(len, m.values())) for m in encoded]) / 1e6
    print(
        f"{name:<10} encoded      {mb:.3f} MB/sample  encode {enc_ms:6.0f} ms  decode {dec_wall:5.1f} ms "
        f"(CPU {dec_cpu:5.1f}), into batch rows {row_wall:5.1f} ms (CPU {row_cpu:5.1f}) (medians)"
    )
    for fmt in FORMATS:
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            meta = dataset_metadata(fmt, grid, {"gt_classes": ["vehicles"]}, counts={"samples": len(samples)})
            rows = write_shard(fmt, d / "shards" / f"t-0{shard_suffix(fmt)}", [(s, {}) for s in samples], meta)
            write_manifest(d, rows)
            write_dataset_metadata(d, meta)
            disk = sum(p.stat().st_size for p in (d / "shards").rglob("*") if p.is_file())
            ds = open_dataset(d)
            t = time.perf_counter()
            n = 0
            for _ in range(repeats):
                for _s in ds:
                    n += 1
            rate = n / (time.perf_counter() - t)
            print(f"{name:<10} {fmt:<12} {disk / len(samples) / 1e6:.3f} MB/sample on disk  iterate {rate:5.1f} samples/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic", type=int, default=4)
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    grid = get_grid(args.grid)
    real = real_samples(grid)
    if real:
        measure("real", real, grid, args.repeats)
    else:
        print(f"real WOMD samples not found in {WOMD.resolve()}; skipped")
    if args.synthetic:
        measure("synthetic", synthetic_samples(grid, args.synthetic), grid, args.repeats)
    load = os.getloadavg()
    print(f"load average (1, 5, 15 min) {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
