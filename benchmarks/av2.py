"""Argoverse 2 end to end: `occflow-data rasterize AV2_DIR --grid av2-paper --workers 1` on many scenes, timed,
and the bytes each sample takes.

Input: the real Argoverse 2 scenario (read from ../shared/data/av2) copied --copies times into scenario
directories of their own, copy i with the scenario id '<id>-c<i:05d>' (the parquet's scenario_id column, the
directory and file names rewritten), so every copy is a distinct scene of real data; and --synthetic scenes of
`occflow-data synth --format av2` for a second, busier mix (more agents, every object type).

Measured, per input and shard format (zarr, webdataset):
- the CLI as a subprocess: wall and CPU time of the child (getrusage); start-up is the same command on one scene
  (the minimum of --startup-runs), so (full - start-up) / (scenes - 1) is the steady cost per scene;
- the inner parts in this process, per scene (minimum CPU time over --repeats): read (parquet + map json into the
  canonical scenario), rasterize to compact layers, encode the sample;
- bytes per sample on disk (the shard files only, and the whole dataset directory).

Usage:
    .venv/bin/python benchmarks/av2.py [--copies 100] [--synthetic 50] [--repeats 5] [--startup-runs 3]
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

REPO = Path(__file__).resolve().parents[1]
AV2_DIR = REPO / ".." / "shared" / "data" / "av2"
CLI = Path(sys.executable).with_name("occflow-data")
GRID = "av2-paper"


def make_copies(real: Path, out_dir: Path, copies: int) -> Path:
    """`copies` scenario directories under out_dir, each the real scene under the id '<id>-c<i:05d>'."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from occflow_data.readers.av2 import scenario_files

    parquet, map_file = scenario_files(real)
    table = pq.read_table(parquet)
    sid = table.column("scenario_id")[0].as_py()
    col = table.schema.get_field_index("scenario_id")
    for i in range(copies):
        new = f"{sid}-c{i:05d}"
        d = out_dir / new
        d.mkdir(parents=True, exist_ok=True)
        pq.write_table(table.set_column(col, "scenario_id", pa.array([new] * table.num_rows)),
                       d / f"scenario_{new}.parquet")
        shutil.copy(map_file, d / f"log_map_archive_{new}.json")
    return out_dir


def make_synthetic(out_dir: Path, n: int) -> Path:
    subprocess.run([str(CLI), "synth", "--format", "av2", "--out", str(out_dir), "--scenarios", str(n)], check=True,
                   capture_output=True)
    return out_dir


def run_cli(inputs: list[str], out: Path, fmt: str) -> dict:
    """Run the rasterize CLI once in a child process; wall and CPU seconds of that child."""
    if out.exists():
        shutil.rmtree(out)
    cmd = [str(CLI), "rasterize", *inputs, "--out", str(out), "--format", fmt, "--grid", GRID, "--workers", "1",
           "--quiet"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}


def sizes(ds: Path) -> dict:
    from occflow_data import open_dataset

    n = len(open_dataset(ds))
    shard_bytes = sum(p.stat().st_size for p in (ds / "shards").rglob("*") if p.is_file())
    all_bytes = sum(p.stat().st_size for p in ds.rglob("*") if p.is_file())
    return {"samples": n, "shard_bytes_per_sample": shard_bytes / n, "dir_bytes_per_sample": all_bytes / n}


def cpu_s(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def inner(scene_dir: Path, repeats: int) -> dict:
    """CPU seconds of read, rasterize (compact layers) and encode for one scene, in this process."""
    from occflow_data.raster.compact import rasterize_compact
    from occflow_data.raster.config import RasterConfig
    from occflow_data.readers.av2 import read_scenario
    from occflow_data.schema.grids import get_grid
    from occflow_data.format.members import encode_values

    grid = get_grid(GRID)
    scenario = read_scenario(scene_dir)
    read = cpu_s(lambda: read_scenario(scene_dir), repeats)
    raster = cpu_s(lambda: rasterize_compact(scenario, grid, RasterConfig(), reuse=True), repeats)
    sample = rasterize_compact(scenario, grid, RasterConfig(), reuse=True)
    encode = cpu_s(lambda: encode_values(sample, grid.input_size), repeats)
    return {"read_cpu_s": read, "rasterize_cpu_s": raster, "encode_cpu_s": encode}


def measure(name: str, root: Path, work: Path, formats: list[str], startup_runs: int, repeats: int) -> dict:
    dirs = sorted(p for p in root.iterdir() if p.is_dir())
    out = {"input": name, "scenes": len(dirs), "inner": inner(dirs[0], repeats), "formats": {}}
    for fmt in formats:
        full = run_cli([str(root)], work / f"{name}-{fmt}", fmt)
        size = sizes(work / f"{name}-{fmt}")
        start = min((run_cli([str(dirs[0])], work / f"{name}-{fmt}-one", fmt) for _ in range(startup_runs)),
                    key=lambda r: r["cpu_s"])
        n = len(dirs)
        out["formats"][fmt] = {
            "full": full, "startup": start, **size,
            "steady_cpu_s_per_scene": (full["cpu_s"] - start["cpu_s"]) / max(n - 1, 1),
            "steady_wall_s_per_scene": (full["wall_s"] - start["wall_s"]) / max(n - 1, 1),
            "cpu_s_per_scene": full["cpu_s"] / n, "wall_s_per_scene": full["wall_s"] / n,
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=100)
    ap.add_argument("--synthetic", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--startup-runs", type=int, default=3)
    ap.add_argument("--formats", nargs="+", default=["zarr", "webdataset"])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    real = next((d for d in sorted(AV2_DIR.glob("*")) if d.is_dir()), None) if AV2_DIR.is_dir() else None
    results = {"load_before": os.getloadavg(), "grid": GRID, "runs": []}
    with tempfile.TemporaryDirectory(prefix="occflow-av2-bench-") as tmp:
        work = Path(tmp)
        if real is not None and args.copies:
            results["runs"].append(measure("real", make_copies(real, work / "real", args.copies), work,
                                           args.formats, args.startup_runs, args.repeats))
        else:
            print(f"no Argoverse 2 scenario in {AV2_DIR}: skipping the real-data run", file=sys.stderr)
        if args.synthetic:
            results["runs"].append(measure("synthetic", make_synthetic(work / "synthetic", args.synthetic), work,
                                           args.formats, args.startup_runs, args.repeats))
    results["load_after"] = os.getloadavg()
    for run in results["runs"]:
        i = run["inner"]
        print(f"{run['input']}: {run['scenes']} scenes at {GRID}; inner CPU per scene: read "
              f"{i['read_cpu_s'] * 1e3:.0f} ms, rasterize {i['rasterize_cpu_s'] * 1e3:.0f} ms, encode "
              f"{i['encode_cpu_s'] * 1e3:.0f} ms")
        for fmt, r in run["formats"].items():
            print(f"  {fmt}: CLI {r['full']['wall_s']:.1f} s wall / {r['full']['cpu_s']:.1f} s CPU for the job "
                  f"(start-up {r['startup']['cpu_s']:.1f} s CPU); steady {r['steady_cpu_s_per_scene'] * 1e3:.0f} ms "
                  f"CPU / {r['steady_wall_s_per_scene'] * 1e3:.0f} ms wall per scene; "
                  f"{r['shard_bytes_per_sample'] / 1e3:.1f} kB shards / {r['dir_bytes_per_sample'] / 1e3:.1f} kB "
                  "directory per sample")
    print(f"load average before {results['load_before']}, after {results['load_after']}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
