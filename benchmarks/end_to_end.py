"""The write path end to end: `occflow-data rasterize ... --grid paper --workers 1` on many real scenes, timed.

Input: the two real WOMD records (read in place from ../shared/data/womd), each repeated --copies times with a
distinct scenario id per copy (the Scenario proto's `scenario_id` and the tf.Example's `scenario/id` rewritten
with the bundled protos), so duplicate-id handling plays no part: two TFRecord files, one per record format.

Measured, per format (zarr, webdataset):
- the CLI run as a subprocess: wall time and CPU time of the child (getrusage), per scene;
- job start-up: the same command on one copy of each file (interpreter start, imports, job set-up, merge; the
  minimum of --startup-runs runs), so (full - start-up) / (scenes - 2) is the per-scene cost of the steady state,
  given as the median of --full-runs runs of the whole job and their range (one run's start-up varies by up to
  ~1 s CPU on the 2-vCPU VM, so a short job's steady figure varies by +-15 ms: hence 100 copies by default);
- the inner parts in this process, per scene (minimum CPU time over --repeats): read (framing + parse + convert),
  rasterize to compact layers (occflow_data.raster.compact), encode (format.members.encode_values), and
  rasterize + encode + write of a one-sample shard through storage.write_shard (fsync included);
- bytes per sample on disk (the shard files only, and the whole dataset directory).

Usage:
    .venv/bin/python benchmarks/end_to_end.py [--copies 100] [--full-runs 3] [--repeats 5] [--startup-runs 3]
        [--formats zarr webdataset] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
WOMD_DIR = REPO / ".." / "shared" / "data" / "womd"
REAL_FILES = {"scenario": "motion_data_one_scenario.tfrecord", "example": "motion_data_one_example.tfrecord"}
CLI = Path(sys.executable).with_name("occflow-data")


def make_copies(out_dir: Path, copies: int) -> list[Path]:
    """Two TFRecords: each real record repeated `copies` times, copy i with scenario id '<id>c<i:05d>'."""
    from occflow_data.readers.protos import example_pb2, scenario_pb2
    from occflow_data.readers.tfrecord import TFRecordWriter, iter_records

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind, name in REAL_FILES.items():
        data = next(iter(iter_records(WOMD_DIR / name))).data
        path = out_dir / f"{kind}-x{copies}.tfrecord"
        with TFRecordWriter(path) as w:
            for i in range(copies):
                if kind == "scenario":
                    msg = scenario_pb2.Scenario.FromString(data)
                    msg.scenario_id = f"{msg.scenario_id}c{i:05d}"
                else:
                    msg = example_pb2.Example.FromString(data)
                    ids = msg.features.feature["scenario/id"].bytes_list.value
                    ids[0] = ids[0] + f"c{i:05d}".encode()
                w.write(msg.SerializeToString())
        paths.append(path)
    return paths


def run_cli(inputs: list[Path], out: Path, fmt: str) -> dict:
    """Run the rasterize CLI once in a child process; wall and CPU seconds of that child."""
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(CLI), "rasterize", *map(str, inputs), "--out", str(out), "--format", fmt, "--grid", "paper",
           "--workers", "1", "--quiet"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "sys_s": after.ru_stime - before.ru_stime}


def disk_bytes(root: Path) -> tuple[int, int]:
    """(bytes of the shard files, bytes of every file of the dataset directory)."""
    shards = sum(p.stat().st_size for p in (root / "shards").rglob("*") if p.is_file())
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    return shards, total


def inner_parts(repeats: int) -> dict[str, float]:
    """Minimum CPU ms per real scene of each part of the write path, in this process."""
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.raster.config import RasterConfig
    from occflow_data.memory import reuse_freed_memory
    from occflow_data.readers.womd import read_scenarios
    from occflow_data.schema import PAPER
    from occflow_data.storage import write_shard
    from occflow_data.dataset import dataset_metadata
    from occflow_data.format.members import encode_values

    reuse_freed_memory()
    config = RasterConfig()
    meta = dataset_metadata("zarr", PAPER, config.to_metadata())

    def best(fn) -> float:
        fn()
        times = []
        for _ in range(repeats):
            t0 = time.process_time()
            fn()
            times.append(time.process_time() - t0)
        return min(times) * 1e3

    out: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in REAL_FILES.values():
            path = WOMD_DIR / name
            scenario = read_scenarios(path)[0]
            compact = rasterize_compact(scenario, PAPER, config)
            parts = {
                "read": lambda: read_scenarios(path),
                "rasterize_compact": lambda: rasterize_compact(scenario, PAPER, config, reuse=True),
                "encode": lambda: encode_values(compact, PAPER.input_size),
            }
            for fmt in ("zarr", "webdataset"):
                suffix = ".zarr" if fmt == "zarr" else ".tar"
                parts[f"rasterize_encode_write_{fmt}"] = lambda fmt=fmt, suffix=suffix: write_shard(
                    fmt, Path(tmp) / f"s{suffix}", [(rasterize_compact(scenario, PAPER, config, reuse=True), {})], meta)
            for k, fn in parts.items():
                out.setdefault(k, []).append(best(fn))
    return {k: float(np.mean(v)) for k, v in out.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=100, help="copies of each real record (scenes = 2 x copies)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--formats", nargs="+", default=["zarr", "webdataset"])
    ap.add_argument("--startup-runs", type=int, default=3, help="runs of the one-copy job (its minimum is taken)")
    ap.add_argument("--full-runs", type=int, default=3, help="runs of the whole job (the median steady figure)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not all((WOMD_DIR / f).is_file() for f in REAL_FILES.values()):
        print(f"real WOMD records not found in {WOMD_DIR}", file=sys.stderr)
        return 1
    result: dict = {"load_before": os.getloadavg(), "copies": args.copies}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        full = make_copies(tmp / "in", args.copies)
        one = make_copies(tmp / "in1", 1)
        scenes = 2 * args.copies
        for fmt in args.formats:
            # start-up varies by ~1 s CPU from run to run on the shared VM: its minimum over a few runs
            starts = [run_cli(one, tmp / f"start-{fmt}", fmt) for _ in range(args.startup_runs)]
            start = {k: min(s[k] for s in starts) for k in starts[0]}
            runs = [run_cli(full, tmp / f"out-{fmt}", fmt) for _ in range(args.full_runs)]
            shards, total = disk_bytes(tmp / f"out-{fmt}")
            steady = {k: sorted((r[k] - start[k]) / (scenes - 2) * 1e3 for r in runs) for k in start}
            run = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
            result[fmt] = {
                "scenes": scenes, **run, "startup_wall_s": start["wall_s"], "startup_cpu_s": start["cpu_s"],
                "per_scene_wall_ms": run["wall_s"] / scenes * 1e3, "per_scene_cpu_ms": run["cpu_s"] / scenes * 1e3,
                "steady_wall_ms": float(np.median(steady["wall_s"])),
                "steady_cpu_ms": float(np.median(steady["cpu_s"])),
                "steady_cpu_ms_range": [steady["cpu_s"][0], steady["cpu_s"][-1]],
                "steady_wall_ms_range": [steady["wall_s"][0], steady["wall_s"][-1]],
                "steady_sys_ms": float(np.median(steady["sys_s"])),
                "shard_mb_per_sample": shards / scenes / 1e6, "dir_mb_per_sample": total / scenes / 1e6,
            }
    try:
        result["inner_cpu_ms"] = inner_parts(args.repeats)
    except ImportError as e:  # the layout of an older checkout
        result["inner_cpu_ms"] = f"not available: {e}"
    result["load_after"] = os.getloadavg()
    print(f"load {result['load_before'][0]:.2f} -> {result['load_after'][0]:.2f}")
    for fmt in args.formats:
        r = result[fmt]
        print(f"{fmt:>10}: {r['scenes']} scenes {r['wall_s']:.1f} s wall / {r['cpu_s']:.1f} s CPU "
              f"({r['per_scene_wall_ms']:.0f} / {r['per_scene_cpu_ms']:.0f} ms per scene); start-up "
              f"{r['startup_wall_s']:.2f} s wall / {r['startup_cpu_s']:.2f} s CPU; steady "
              f"{r['steady_wall_ms']:.1f} ms wall / {r['steady_cpu_ms']:.1f} ms CPU per scene (median of "
              f"{args.full_runs}; CPU {r['steady_cpu_ms_range'][0]:.1f}-{r['steady_cpu_ms_range'][1]:.1f}) "
              f"({r['steady_sys_ms']:.1f} of it system); "
              f"{r['shard_mb_per_sample']:.4f} MB/sample shards, {r['dir_mb_per_sample']:.4f} MB/sample directory")
    print("inner parts, CPU ms per real scene:", result["inner_cpu_ms"])
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
