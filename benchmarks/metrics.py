"""Benchmark: occupancy-flow metric evaluation time for N synthetic scenes (default 1,000) at 8 x 256 x 256.

Measures (1) the numpy metrics alone (`compute_per_scenario_metrics`, 4 scenes a call as `evaluate` does),
(2) a full `evaluate_submissions` over a submission written and read back from disk (zlib decode + dequantize +
metrics), and optionally (3) the torch twin on CPU and, if present, on a GPU.

    .venv/bin/python benchmarks/metrics.py --scenes 1000 [--torch] [--json out.json]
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

from occflow_data.metrics import compute_per_scenario_metrics
from occflow_data.metrics.evaluate import evaluate_submissions
from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, read_submission, \
    write_submission_files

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


def _stack(items: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.stack([d[k] for d in items]) for k in items[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--distinct", type=int, default=16, help="distinct synthetic scenes, cycled")
    ap.add_argument("--torch", action="store_true", help="also time hope_model.metrics on CPU (and CUDA if present)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()

    base = [synthetic_scene(s) for s in range(args.distinct)]
    ids = [f"scene{i:05d}" for i in range(args.scenes)]
    result: dict = {"scenes": args.scenes, "load_average_at_start": list(os.getloadavg()), "cpus": os.cpu_count(), "grid": [WAYPOINTS, SIZE, SIZE], "machine": platform.platform()}

    t0, c0 = time.perf_counter(), time.process_time()
    for start in range(0, args.scenes, 4):
        chunk = [base[i % args.distinct] for i in range(start, min(start + 4, args.scenes))]
        compute_per_scenario_metrics(_stack([c[0] for c in chunk]), _stack([c[1] for c in chunk]))
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    result["metrics_only_s"] = dt
    result["metrics_only_ms_per_scene"] = 1000 * dt / args.scenes
    result["metrics_only_cpu_ms_per_scene"] = 1000 * dc / args.scenes

    info = SubmissionInfo("bench@example.com", "bench", ("bench",), "occflow", "benchmark", "https://example.com",
                          False, False, False, "0")
    with tempfile.TemporaryDirectory() as tmp:
        preds = (ScenarioPredictionArrays(sid, *(base[i % args.distinct][1][k] for k in
                                                 ("observed_occupancy", "occluded_occupancy", "flow")))
                 for i, sid in enumerate(ids))
        t0 = time.perf_counter()
        paths = write_submission_files(Path(tmp), preds, info, num_shards=4)
        result["write_submission_s"] = time.perf_counter() - t0
        result["submission_mb"] = sum(p.stat().st_size for p in paths) / 2**20
        t0, c0 = time.perf_counter(), time.process_time()
        sub = read_submission(paths)
        gt = ({"scenario_id": sid, **{f"gt_vehicles_{k}": v for k, v in base[i % args.distinct][0].items()}}
              for i, sid in enumerate(ids))
        res = evaluate_submissions(gt, sub)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    assert res.num_scored == args.scenes
    result["evaluate_s"] = dt
    result["evaluate_ms_per_scene"] = 1000 * dt / args.scenes
    result["evaluate_cpu_ms_per_scene"] = 1000 * dc / args.scenes
    result["metrics"] = res.metrics

    if args.torch:
        import torch

        from hope_model.metrics import occupancy_flow_metrics_torch

        devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
        batch = 8
        t_np = _stack([base[i % args.distinct][0] for i in range(batch)])
        p_np = _stack([base[i % args.distinct][1] for i in range(batch)])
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
