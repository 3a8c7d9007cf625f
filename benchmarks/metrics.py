"""Benchmark: occupancy-flow metric evaluation time for N synthetic scenes (default 1,000) at 8 x 256 x 256.

Measures, with the load average before each part and wall and CPU time (CPU of this process; workers' CPU is not
in it):
  (1) the numpy metrics alone, one scene a call (`score_scenario`, float predictions as a model gives them);
  (2) `evaluate_submissions` over a submission written and read back from disk (zlib decode + dequantize +
      metrics) with in-memory ground truth, in this process and with --workers processes;
  (3) `evaluate_dataset`, what `occflow-data evaluate` runs: ground truth in a zarr dataset on disk (GT members
      only), submission files, in this process and with --workers processes; it checks that the per-scenario
      numbers are identical for both;
  and optionally (4) the torch twin on CPU and, if present, on a GPU.

    .venv/bin/python benchmarks/metrics.py --scenes 1000 [--workers 2] [--torch] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from occflow_data.metrics.evaluate import available_workers, evaluate_dataset, evaluate_submissions
from occflow_data.metrics.score_jobs import score_scenario
from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, read_submission, \
    write_submission_files
from occflow_data.schema.grids import CHALLENGE
from occflow_data.storage import write_shard
from occflow_data.dataset import dataset_metadata, write_dataset_metadata, write_manifest

SIZE, WAYPOINTS = 256, 8


def synthetic_scene(seed: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """~30 moving boxes (truth) and blurred, jittered boxes with noisy flow (prediction)."""
    rng = np.random.default_rng(seed)
    n = 30
    pos = rng.uniform(20, SIZE - 20, (n, 2))
    vel = rng.uniform(-10, 10, (n, 2))
    half = rng.uniform([2, 4], [4, 9], (n, 2))
    observed = rng.random(n) < 0.7
    rows, cols = np.mgrid[0:SIZE, 0:SIZE].astype(np.float32)
    shp = (WAYPOINTS, SIZE, SIZE)
    t = {k: np.zeros(shp, np.float32) for k in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy")}
    t["flow"] = np.zeros(shp + (2,), np.float32)
    for k in range(WAYPOINTS):
        for i in range(n):
            c, r = pos[i] + vel[i] * (k + 1)
            box = (np.abs(cols - c) <= half[i, 0]) & (np.abs(rows - r) <= half[i, 1])
            prev = (np.abs(cols - c + vel[i, 0]) <= half[i, 0]) & (np.abs(rows - r + vel[i, 1]) <= half[i, 1])
            t["observed_occupancy" if observed[i] else "occluded_occupancy"][k][box] = 1.0
            t["flow_origin_occupancy"][k][prev] = 1.0
            t["flow"][k][box] = -np.round(vel[i])
    p = {}
    for key in ("observed_occupancy", "occluded_occupancy"):
        blurred = np.stack([cv2.GaussianBlur(np.roll(t[key][k], rng.integers(-2, 3), axis=1), (0, 0), 2.0)
                            for k in range(WAYPOINTS)])
        p[key] = np.clip(blurred * 1.5, 0, 1).astype(np.float32)
    p["flow"] = (t["flow"] + rng.normal(0, 1.0, t["flow"].shape) * (t["flow"] != 0)).astype(np.float32)
    return t, p


def _timed(result: dict, name: str, scenes: int, fn):
    """Run fn(), recording load average before, wall and CPU seconds and per-scene milliseconds under `name`."""
    load = list(os.getloadavg())
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    result[name] = {"load_average_before": load, "wall_s": dt, "wall_ms_per_scene": 1000 * dt / scenes,
                    "cpu_s_this_process": dc, "cpu_ms_per_scene_this_process": 1000 * dc / scenes}
    return out


def _write_gt_dataset(out: Path, base: list, ids: list[str], shard_size: int = 250) -> None:
    """A zarr dataset holding only scenario_id and the gt_vehicles_* members of every scene."""
    meta = dataset_metadata("zarr", CHALLENGE)
    rows = []
    for s, start in enumerate(range(0, len(ids), shard_size)):
        items = (({"scenario_id": sid, **{f"gt_vehicles_{k}": v for k, v in base[i % len(base)][0].items()}},
                  {"source_file": "synthetic", "source_record": i, "source_offset": 0})
                 for i, sid in enumerate(ids[start : start + shard_size], start))
        rows += write_shard("zarr", out / "shards" / f"bench-{s}.zarr", items, meta)
    write_manifest(out, rows)
    write_dataset_metadata(out, {**meta, "counts": {"samples": len(rows)}})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--distinct", type=int, default=16, help="distinct synthetic scenes, cycled")
    ap.add_argument("--workers", type=int, default=available_workers(), help="processes for the parallel runs")
    ap.add_argument("--skip-serial-evaluate", action="store_true", help="time evaluate only with --workers")
    ap.add_argument("--torch", action="store_true",
                    help="also time hope_model.training.metrics on CPU (and CUDA if present)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()

    base = [synthetic_scene(s) for s in range(args.distinct)]
    ids = [f"scene{i:05d}" for i in range(args.scenes)]
    n = args.scenes
    result: dict = {"scenes": n, "cpus": available_workers(), "workers": args.workers,
                    "grid": [WAYPOINTS, SIZE, SIZE], "machine": platform.platform(),
                    "cv2_threads_main_process": cv2.getNumThreads()}

    _timed(result, "metrics_only", n, lambda: [score_scenario(
        {f"gt_vehicles_{k}": v for k, v in base[i % args.distinct][0].items()}, base[i % args.distinct][1])
        for i in range(n)])

    info = SubmissionInfo("bench@example.com", "bench", ("bench",), "occflow", "benchmark", "https://example.com",
                          False, False, False, "0")
    with tempfile.TemporaryDirectory() as tmp:
        preds = (ScenarioPredictionArrays(sid, *(base[i % args.distinct][1][k] for k in
                                                 ("observed_occupancy", "occluded_occupancy", "flow")))
                 for i, sid in enumerate(ids))
        t0 = time.perf_counter()
        paths = write_submission_files(Path(tmp) / "sub", preds, info, num_shards=4)
        result["write_submission_s"] = time.perf_counter() - t0
        result["submission_mb"] = sum(p.stat().st_size for p in paths) / 2**20
        t0 = time.perf_counter()
        _write_gt_dataset(Path(tmp) / "ds", base, ids)
        result["write_gt_dataset_s"] = time.perf_counter() - t0

        def in_memory(workers: int):
            sub = read_submission(paths)
            gt = ({"scenario_id": sid, **{f"gt_vehicles_{k}": v for k, v in base[i % args.distinct][0].items()}}
                  for i, sid in enumerate(ids))
            return evaluate_submissions(gt, sub, workers=workers)

        runs = {}
        for workers in ([] if args.skip_serial_evaluate else [1]) + [args.workers]:
            res = _timed(result, f"evaluate_in_memory_gt_workers_{workers}", n, lambda: in_memory(workers))
            assert res.num_scored == n
            runs[f"in_memory_{workers}"] = res
            res = _timed(result, f"evaluate_dataset_workers_{workers}", n,
                         lambda: evaluate_dataset(Path(tmp) / "ds", paths, workers=workers))
            assert res.num_scored == n
            runs[f"dataset_{workers}"] = res
    first = next(iter(runs.values()))
    result["per_scenario_identical_across_runs"] = all(r.per_scenario == first.per_scenario for r in runs.values())
    result["metrics"] = first.metrics

    if args.torch:
        import torch

        from hope_model.training.metrics import occupancy_flow_metrics_torch

        devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
        batch = 8
        t_np = {k: np.stack([base[i % args.distinct][0][k] for i in range(batch)]) for k in base[0][0]}
        p_np = {k: np.stack([base[i % args.distinct][1][k] for i in range(batch)]) for k in base[0][1]}
        for dev in devices:
            tt = {k: torch.from_numpy(v).to(dev) for k, v in t_np.items()}
            pp = {k: torch.from_numpy(v).to(dev) for k, v in p_np.items()}
            occupancy_flow_metrics_torch(tt, pp)
            reps = 3 if dev == "cpu" else 20
            if dev == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            for _ in range(reps):
                out = occupancy_flow_metrics_torch(tt, pp)
            float(out["vehicles_observed_auc"])
            if dev == "cuda":
                torch.cuda.synchronize()
            result[f"torch_{dev}_ms_per_scene"] = 1000 * (time.perf_counter() - t0) / (reps * batch)
            if dev == "cuda":
                result["cuda_device"] = torch.cuda.get_device_name()

    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
