"""Bytes per sample of both shard formats and read speed (dense, packed, occupancy only), real and synthetic scenes.

    .venv/bin/python benchmarks/sizes.py [--synthetic N] [--grid paper|challenge] [--repeats R] [--json F]

Real samples: the two WOMD records, rasterized to compact layers and encoded as `occflow-data rasterize` writes
them; synthetic: the storage tests' realistic builders (dense arrays, encoded by the dense encoder). For each:
encoded MB/sample, MB/sample on disk in each format (shard files / samples), encode CPU ms, and the read of a
whole dataset through open_dataset in each format, as CPU ms per sample (time.process_time, median of --repeats
passes; the median wall ms beside it) and samples/s per core (1000 / CPU ms): dense (every key as SPEC arrays),
packed (input_2d, gt and 3D as the loader hands them over), occupancy only (channels="occupancy", dense and
packed). Every round trip is checked bit for bit. The load average is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from occflow_data.schema import get_grid
from occflow_data.storage import FORMATS
from occflow_data.dataset import open_dataset, write_dataset
from occflow_data.format.members import decode_members, encode_values, tar_members

ROOT = Path(__file__).resolve().parents[1]
WOMD = ROOT / ".." / "shared" / "data" / "womd"


def real_samples(grid) -> list:
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.readers.womd import read_scenarios

    files = sorted(WOMD.glob("*.tfrecord")) if WOMD.is_dir() else []
    return [rasterize_compact(s, grid) for f in files for s in read_scenarios(f)]


def synthetic_samples(grid, n: int) -> list[dict]:
    sys.path.insert(0, str(ROOT / "tests"))  # the tests' sample builders (occflow_testing)
    from occflow_testing.samples import realistic_sample

    return [realistic_sample(grid, seed=i, num_agents=60) for i in range(n)]


def _dense(sample) -> dict:
    return sample.to_dense() if hasattr(sample, "to_dense") else sample


def _check_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys(), (sorted(a), sorted(b))
    for k, v in a.items():
        if isinstance(v, np.ndarray):
            assert v.dtype == b[k].dtype and v.shape == b[k].shape and v.tobytes() == b[k].tobytes(), k
        else:
            assert v == b[k], k


WALL: dict[str, float] = {}  # measurement name -> median wall ms per sample (printed beside the CPU figures)


def _read_ms(root: Path, repeats: int, packed: bool = False, name: str = "", **kw) -> float:
    """Median over passes of CPU ms per sample to read the whole dataset (wall ms in WALL[name])."""
    ds = open_dataset(root, **kw)
    per, wall = [], []
    for _ in range(repeats):
        c, w = time.process_time(), time.perf_counter()
        for i in range(len(ds)):
            ds.get(i, packed=packed)
        per.append((time.process_time() - c) / len(ds) * 1e3)
        wall.append((time.perf_counter() - w) / len(ds) * 1e3)
    WALL[name] = float(np.median(wall))
    return float(np.median(per))


def measure(name: str, samples: list, grid, repeats: int) -> dict:
    c = time.process_time()
    encoded = [tar_members(encode_values(s, grid.input_size)) for s in samples]
    enc_ms = (time.process_time() - c) / len(samples) * 1e3
    dense = [_dense(s) for s in samples]
    for s, m in zip(dense, encoded):
        _check_same(s, decode_members(m))
    out = {"samples": len(samples), "encode_cpu_ms": enc_ms,
           "encoded_mb": [sum(map(len, m.values())) / 1e6 for m in encoded]}
    print(f"{name:<10} encoded {np.mean(out['encoded_mb']):.4f} MB/sample "
          f"({', '.join(f'{x:.4f}' for x in out['encoded_mb'])})  encode {enc_ms:.1f} ms CPU")
    for fmt in FORMATS:
        with tempfile.TemporaryDirectory() as d:
            root = write_dataset(Path(d) / "ds", fmt, samples, grid, {"gt_classes": ["vehicles"]}, per_shard=32)
            disk = sum(p.stat().st_size for p in (root / "shards").rglob("*") if p.is_file())
            for s, got in zip(dense, open_dataset(root)):
                _check_same(s, got)
            r = {
                "disk_mb": disk / len(samples) / 1e6,
                # reuse_outputs: the dense rasters decoded into the arrays of dropped samples (opt-in, read-only);
                # dense_fresh: open_dataset's default, a fresh array per sample
                "dense_ms": _read_ms(root, repeats, name="dense", reuse_outputs=True),
                "dense_fresh_ms": _read_ms(root, repeats, name="dense_fresh"),
                "packed_ms": _read_ms(root, repeats, packed=True, name="packed", reuse_outputs=True),
                "occupancy_dense_ms": _read_ms(root, repeats, columns=["input_2d"], channels="occupancy",
                                               name="occupancy_dense", reuse_outputs=True),
                "occupancy_packed_ms": _read_ms(root, repeats, packed=True, columns=["input_2d"],
                                                channels="occupancy", name="occupancy_packed", reuse_outputs=True),
                "all_2d_dense_ms": _read_ms(root, repeats, columns=["input_2d"], name="all_2d_dense",
                                            reuse_outputs=True),
            }
            r["wall"] = dict(WALL)  # ms per sample
        out[fmt] = r
        print(f"{name:<10} {fmt:<11} {r['disk_mb']:.4f} MB/sample on disk; CPU ms per sample (samples/s per core) "
              "[wall ms]: " + ", ".join(f"{k[:-3]} {v:.1f} ({1e3 / v:.0f}) [{WALL[k[:-3]]:.1f}]"
                                       for k, v in r.items() if k.endswith("_ms")))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic", type=int, default=4)
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    grid = get_grid(args.grid)
    result = {"load_before": os.getloadavg()}
    real = real_samples(grid)
    if real:
        result["real"] = measure("real", real, grid, args.repeats)
    else:
        print(f"real WOMD samples not found in {WOMD.resolve()}; skipped")
    if args.synthetic:
        result["synthetic"] = measure("synthetic", synthetic_samples(grid, args.synthetic), grid, args.repeats)
    result["load_after"] = os.getloadavg()
    print(f"load average (1, 5, 15 min) before {result['load_before'][0]:.2f}, after {result['load_after'][0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
