"""Train the `tiny` HOPE-Swin with hope-train on some scenes and score it on held-out ones, traced flow gradient on/off.

    .venv/bin/python benchmarks/heldout.py [--steps 300] [--synthetic 16] [--threads 2] [--json out.json]

Scenes: the two real WOMD records (../shared/data/womd, when present) and `--synthetic` generated ones
(`occflow_data.synth.generate_scenarios`, seed 7), rasterized at the challenge grid and written as zarr shards. Split:
training = real record `--train-real` + the first 3/4 of the synthetic scenes; held out = the other real record + the
rest. Each mode runs `hope_model.training.train.train` (the hope-train loop: streamed shards, AdamW, cosine from `--lr`
to 0, gradient clip 1, validation with the torch metrics on the device) with the same seed:

- bounded: the traced loss reaches the flow, its gradient bounded per cell (`traced_flow_floor`, the default);
- detached: `traced_flow_gradient=False`, the traced loss trains only the occupancy.

Reported: the held-out metrics at every `--eval-every` steps (flow-grounded AUC and IoU, EPE, observed AUC) and
the mean training loss parts of the last logging interval. A tiny model on a few scenes: the numbers compare the
two modes with each other, they are not the report's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from hope_model.training.train import train
from hope_model.training.train_config import config_from_dict
from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema.grids import CHALLENGE
from occflow_data.dataset import write_dataset
from occflow_data.synth import generate_scenarios

WOMD_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "womd"
MODES = {"bounded": {}, "detached": {"traced_flow_gradient": False}}
KEYS = ("vehicles_flow_warped_occupancy_auc", "vehicles_flow_warped_occupancy_iou", "vehicles_flow_epe",
        "vehicles_observed_auc", "vehicles_observed_iou")


def write_split(root: Path, num_synthetic: int, train_real: int) -> dict:
    """Rasterize and write the training and held-out datasets; returns their paths and scenario ids."""
    real = []
    files = sorted(WOMD_DIR.glob("*.tfrecord")) if WOMD_DIR.is_dir() else []
    if files:
        from occflow_data.readers.womd import read_scenarios

        real = [s for f in files for s in read_scenarios(f)]
    synth = generate_scenarios(num_synthetic, seed=7)
    cut = (3 * num_synthetic) // 4
    train_scenes = ([real[train_real]] if real else []) + synth[:cut]
    held_scenes = [s for i, s in enumerate(real) if i != train_real] + synth[cut:]
    out = {}
    for name, scenes in (("train", train_scenes), ("heldout", held_scenes)):
        samples = [rasterize_sample(s, CHALLENGE, RasterConfig()) for s in scenes]
        out[name] = str(
            write_dataset(root / name, "zarr", samples, CHALLENGE, RasterConfig().to_metadata(), 4, "bench")
        )
        out[f"{name}_ids"] = [s.scenario_id for s in scenes]
    out["real_records"] = len(real)
    return out


def run_mode(split: dict, run: Path, mode: str, args) -> dict:
    """One hope-train run; returns its eval events and the last training record."""
    cfg = config_from_dict({
        "out": str(run), "max_steps": args.steps, "seed": args.seed, "log_every": args.log_every,
        "eval_every": args.eval_every, "ckpt_every": args.steps, "progress": False,
        "data": {"shards": split["train"], "val_shards": split["heldout"], "batch_size": args.batch_size},
        "model": {"variant": "swin", "preset": "tiny", "overrides": MODES[mode]},
        "optim": {"lr": args.lr},
    })
    t0, c0 = time.perf_counter(), time.process_time()
    train(cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [{"step": e["step"], **{k: round(e[k], 4) for k in KEYS}} for e in lines if e.get("event") == "eval"]
    logs = [r for r in lines if "loss" in r and "event" not in r]
    last = {k: round(v, 4) for k, v in logs[-1].items() if isinstance(v, float)}
    return {"mode": mode, "evals": evals, "last_train_interval": last, "wall_s": round(wall, 1),
            "cpu_s": round(cpu, 1), "wall_s_per_step": round(wall / args.steps, 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--eval-every", type=int, default=100)
    ap.add_argument("--log-every", type=int, default=25)
    ap.add_argument("--batch-size", type=int, default=2)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--synthetic", type=int, default=16)
    ap.add_argument("--train-real", type=int, default=0, help="which real record trains (the other is held out)")
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument("--threads", type=int)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    res = {"args": vars(args) | {"json": str(args.json)}, "threads": torch.get_num_threads(),
           "loadavg_start": os.getloadavg(), "runs": []}
    with tempfile.TemporaryDirectory(prefix="occflow-heldout-") as tmp:
        split = write_split(Path(tmp), args.synthetic, args.train_real)
        res["split"] = {k: v for k, v in split.items() if k.endswith("_ids") or k == "real_records"}
        for mode in args.modes:
            r = run_mode(split, Path(tmp) / mode, mode, args)
            res["runs"].append(r)
            print(json.dumps(r), flush=True)
    res["loadavg_end"] = os.getloadavg()
    print(json.dumps({k: v for k, v in res.items() if k != "runs"}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
