"""Rasterizer speed and memory: ms per scenario on one core for each part (GT, 2D, 3D, whole sample), both presets.

Scenes: the real WOMD samples (read in place from ../shared/data/womd when present) and synthetic scenes of the
project's generator. Parts: `gt` = compute_ground_truth (vehicles), `2d` = render_input_layers (draws every input
raster once, including the occupancy the 3D input reuses), `3d` = input_3d_from_layers on those layers, `sample` =
rasterize_sample end to end. Reports the minimum and median wall time over --repeats runs after a warm-up, the
minimum CPU time of this process (time.process_time: less affected by other processes on a shared machine) of the
whole sample, the load average before and after, the peak RSS of this process (resource.getrusage), and, when
/work/venvs/waymo-gt/bin/python exists, the official TensorFlow ground truth time of the real scenes
(scripts/official/make_gt_fixtures.py, run in that venv).

The process first calls occflow_data.memory.reuse_freed_memory(), as the rasterize pipeline's workers do
(freed memory is reused instead of fresh pages every sample); --default-malloc measures without it.

Usage:
    .venv/bin/python benchmarks/rasterize.py [--repeats 5] [--synthetic 4] [--json out.json] [--no-official]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from occflow_data.raster import RasterConfig, rasterize_sample
from occflow_data.raster.ground_truth import compute_ground_truth
from occflow_data.raster.inputs_2d import render_input_layers
from occflow_data.raster.inputs_3d import input_3d_from_layers
from occflow_data.memory import reuse_freed_memory
from occflow_data.readers.womd import read_scenarios
from occflow_data.schema import GRID_PRESETS
from occflow_data.synth import generate_scenarios

REPO = Path(__file__).resolve().parents[1]
WOMD_DIR = REPO / ".." / "shared" / "data" / "womd"
REAL_FILES = ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord")
OFFICIAL_PYTHON = Path("/work/venvs/waymo-gt/bin/python")
OFFICIAL_SCRIPT = REPO / "scripts" / "official" / "make_gt_fixtures.py"


def _times_ms(fn, repeats: int, clock=time.perf_counter) -> list[float]:
    fn()  # warm-up
    out = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        out.append((clock() - t0) * 1e3)
    return out


def bench_scene(scenario, grid, config: RasterConfig, repeats: int) -> dict[str, list[float]]:
    """ms of each part for one scene on one grid."""
    layers = render_input_layers(scenario, grid, config)
    return {
        "gt": _times_ms(lambda: compute_ground_truth(scenario, classes=config.gt_classes), repeats),
        "2d": _times_ms(lambda: render_input_layers(scenario, grid, config), repeats),
        "3d": _times_ms(lambda: input_3d_from_layers(layers), repeats),
        "sample": _times_ms(lambda: rasterize_sample(scenario, grid, config), repeats),
        "sample_cpu": _times_ms(lambda: rasterize_sample(scenario, grid, config), repeats, time.process_time),
    }


def official_gt_ms(repeats: int) -> dict[str, float] | None:
    """Median ms per scene of Waymo's own ground truth on the real samples, or None without its venv."""
    if not OFFICIAL_PYTHON.exists() or not OFFICIAL_SCRIPT.exists() or not WOMD_DIR.exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            [
                str(OFFICIAL_PYTHON),
                str(OFFICIAL_SCRIPT),
                "--womd-dir",
                str(WOMD_DIR),
                "--out",
                tmp,
                "--repeats",
                str(repeats),
            ],
            capture_output=True,
            text=True,
            env={
                **os.environ,
                "CUDA_VISIBLE_DEVICES": "",
                "TF_NUM_INTRAOP_THREADS": "1",
                "TF_NUM_INTEROP_THREADS": "1",
            },
        )
    if proc.returncode != 0:
        print(f"official GT run failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
        return None
    found = re.findall(r"^(\w+) \S+ official GT ([0-9.]+) ms/scene", proc.stdout, flags=re.M)
    return {sid: float(ms) for sid, ms in found}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--synthetic", type=int, default=4, help="number of synthetic scenes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grids", default="paper,challenge")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--no-official", action="store_true", help="skip the official TensorFlow ground truth timing")
    ap.add_argument("--default-malloc", action="store_true", help="leave glibc's malloc settings as they are")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    malloc_tuned = False if args.default_malloc else reuse_freed_memory()
    load_before = os.getloadavg()
    config = RasterConfig()

    scenes = []
    for name in REAL_FILES:
        path = WOMD_DIR / name
        if path.exists():
            scenes += [(f"real:{name.split('_')[2]}:{s.scenario_id}", s) for s in read_scenarios(path)]
    scenes += [(f"synthetic:{s.scenario_id}", s) for s in generate_scenarios(args.synthetic, seed=args.seed)]

    rows = []
    for grid_name in args.grids.split(","):
        grid = GRID_PRESETS[grid_name]
        for label, scenario in scenes:
            times = bench_scene(scenario, grid, config, args.repeats)
            rows.append(
                {
                    "grid": grid_name,
                    "scene": label,
                    "agents": scenario.tracks.num_objects,
                    "map_points": scenario.map.num_points,
                    **{f"{k}_ms_min": min(v) for k, v in times.items()},
                    **{f"{k}_ms_median": statistics.median(v) for k, v in times.items()},
                }
            )
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load_after = os.getloadavg()
    official = None if args.no_official else official_gt_ms(args.repeats)

    print("| grid | scene | GT ms | 2D ms | 3D ms | sample ms (min / median) | sample CPU ms (min) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['grid']} | {r['scene']} | {r['gt_ms_min']:.1f} | {r['2d_ms_min']:.1f} | {r['3d_ms_min']:.1f} "
            f"| {r['sample_ms_min']:.1f} / {r['sample_ms_median']:.1f} | {r['sample_cpu_ms_min']:.1f} |"
        )
    for grid_name in args.grids.split(","):
        sel = [r for r in rows if r["grid"] == grid_name]
        print(
            f"\n{grid_name}: mean sample {np.mean([r['sample_ms_min'] for r in sel]):.1f} ms/scenario/core wall, "
            f"{np.mean([r['sample_cpu_ms_min'] for r in sel]):.1f} ms CPU, over {len(sel)} scenes; "
            f"slowest {max(r['sample_ms_min'] for r in sel):.1f} ms wall"
        )
    print(f"peak RSS {peak_rss_mb:.0f} MB; malloc reuse {'on' if malloc_tuned else 'off'}")
    print(f"load average (1, 5, 15 min) before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
          f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    if official:
        for sid, ms in official.items():
            print(f"official TF ground truth {sid}: {ms:.1f} ms/scene (median)")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "rows": rows,
                    "peak_rss_mb": peak_rss_mb,
                    "official_gt_ms": official,
                    "cpus": os.cpu_count(),
                    "malloc_reuse": malloc_tuned,
                    "load_before": load_before,
                    "load_after": load_after,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
