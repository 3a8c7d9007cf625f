"""Benchmark: how much a challenge submission's 8-bit quantization moves the metrics of a model's predictions.

The same predictions are scored twice against the same ground truth: in-process on the float arrays the model
gives (`compute_per_scenario_metrics`, what a training loop's validation reports), and after
`write_submission_files` + `evaluate_dataset` (what `occflow-data evaluate` reports: occupancy stored as
round(p * 255) / 255, flow rounded to whole cells). It prints both means, their difference, and the share of
predicted probabilities that quantize to 0 (p < 1/510), the main cause for a model that predicts small values.

    .venv/bin/python benchmarks/quantization.py --shards demo_out/shards_challenge_wds \\
        --checkpoint demo_out/run_tiny_swin/last.pt [--tta] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hope_model.inference.predict import load_model
from hope_model.inference.tta import predict as predict_batch
from occflow_data import open_dataset
from occflow_data.metrics import (METRIC_NAMES, ScenarioPredictionArrays, SubmissionInfo, compute_per_scenario_metrics,
                                  evaluate_dataset, mean_metrics, write_submission_files)
from occflow_data.schema import get_grid
from occflow_data.torch_adapters import collate_samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shards", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--tta", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    load = os.getloadavg()[0]
    t0 = time.process_time()
    m = load_model(args.checkpoint)
    grid = get_grid(m.model_args["grid"])
    ds = open_dataset(args.shards)
    rows, preds, tiny = [], [], []
    with torch.no_grad():
        for i in range(len(ds)):
            s = ds[i]
            p = {k: v[0].float().numpy() for k, v in
                 predict_batch(m.model, collate_samples([s]), tta=args.tta, input_size=grid.input_size).items()}
            truth = {k: s[f"gt_vehicles_{k}"][None] for k in ("observed_occupancy", "occluded_occupancy",
                                                             "flow_origin_occupancy", "flow")}
            rows += compute_per_scenario_metrics(truth, {k: v[None] for k, v in p.items()})
            tiny.append(float(np.mean((p["observed_occupancy"] > 0) & (p["observed_occupancy"] < 1 / 510))))
            preds.append(ScenarioPredictionArrays(s["scenario_id"], p["observed_occupancy"], p["occluded_occupancy"],
                                                  p["flow"]))
    in_process = mean_metrics(rows)
    with tempfile.TemporaryDirectory() as tmp:
        write_submission_files(Path(tmp), preds, SubmissionInfo.placeholder("quantization-benchmark"), num_shards=1)
        from_files = evaluate_dataset(args.shards, Path(tmp)).metrics
    report = {
        "scenes": len(ds), "checkpoint": str(args.checkpoint), "tta": args.tta, "load_1min": load,
        "cpu_s": time.process_time() - t0,
        "share_of_observed_probabilities_below_1_510": float(np.mean(tiny)),
        "metrics": {n: {"in_process": in_process[n], "submission": from_files[n],
                        "difference": from_files[n] - in_process[n]} for n in METRIC_NAMES},
    }
    print(f"{len(ds)} scenes of {args.shards}, {args.checkpoint} (tta={args.tta}), load {load:.1f}")
    below = report["share_of_observed_probabilities_below_1_510"]
    print(f"observed probabilities in (0, 1/510), which quantize to 0: {below:.1%}")
    print(f"{'metric':<36} {'in-process':>11} {'submission':>11} {'difference':>11}")
    for n, v in report["metrics"].items():
        print(f"{n:<36} {v['in_process']:11.4f} {v['submission']:11.4f} {v['difference']:+11.4f}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
