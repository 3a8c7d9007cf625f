"""The traced loss's gradient form under the paper configs' own recipe: exact, floored, clipped, several seeds.

    nice -n 10 .venv/bin/python benchmarks/traced_recipe.py [--steps 150] [--seeds 0 1 2] [--jobs 2] [--json out.json]
    nice -n 10 .venv/bin/python benchmarks/traced_recipe.py --init-only [--seeds 0 1 2] [--json out.json]

Every run is hope-train itself (`hope_model.training.train.train`: zarr shards on disk, the streamed loader, validation
with the torch metrics) with `paper-hope-swin`'s settings as the packaged config gives them — AdamW lr 2.5e-4, weight
decay 0.01 on every parameter, no warmup, cosine to 0 over the run, **no gradient clipping**, batch 2, the loss weights
500 / 1 / 500 / 1, every Table-2 switch on, the paper preset's flow output scale 1 — shrunk only in width and data:

- width (`NARROW`): the paper preset's depths and structure (RegNetX-32GF's 23 blocks in 4 stages; SwinV2-T's
  2-2-6-2 blocks, patch 2, window 16; 3 BiFPN layers; decoder dilations 1-2-4 in 8 groups), every width divided by
  about 20 (RegNet w0 16 / wa 3.49 / group 8, Swin 24 channels in 1-2-4-8 heads, aggregator and decoder 16,
  ConvLSTM and heads 8): 2.8 M parameters instead of 148.9 M;
- data: the challenge grid (256 x 256 inputs instead of the paper grid's 768 x 768); a few scenes (one real WOMD
  record + synthetic ones, `benchmarks/heldout.py`'s split); `--steps` optimizer steps, the main phase only (no
  SWA epoch); float32, as hope-train runs amp configs on a CPU.

Forms (`HopeConfig.traced_flow_floor` / `traced_flow_bound`): exact (floor 0, the report's gradient), probability
(floor 0.1, each cell's flow gradient scaled by min(1, p_true / floor)), clip (floor 0.1, each cell's flow gradient
clipped at 1 / floor: min(1, W / floor) on objects, whatever the occupancy). Each (form, seed) pair is one run;
seed s fixes the initial weights (the same for every form), the data order and the latent samples.

Reported per run: the training loss parts every `--log-every` steps (the weighted flow term is the same smooth-L1 in
every form, so it says how well the flow fits the training scenes), the held-out metrics every `--eval-every` steps,
the metrics on the training scenes at the end, and at step 0 and at the end the traced term's gradient against the
flow term's on the flow output and on the parameters (`benchmarks/traced_gradient.py`'s measures), on one training
batch. What a small CPU run can and cannot show is said in docs/BENCHMARKS.md beside the figures.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the repo's packages, also from a bare checkout

from benchmarks.heldout import write_split  # noqa: E402
from benchmarks.traced_gradient import _grads  # noqa: E402
from hope_model.config_files import load_config, merge  # noqa: E402

NARROW = dict(
    regnet_w0=16, regnet_wa=69.86 / 20, regnet_wm=2.0, regnet_group_size=8, regnet_stem_width=8,
    swin_embed_dim=24, swin_num_heads=(1, 2, 4, 8),
    fpn_channels=16, latent_channels=4, latent_global_channels=8, decoder_channels=16, lstm_channels=8,
    head_channels=8,
)
FORMS = {
    "exact": {"traced_flow_floor": 0.0},
    "probability": {"traced_flow_floor": 0.1, "traced_flow_bound": "probability"},
    "clip": {"traced_flow_floor": 0.1, "traced_flow_bound": "clip"},
}
KEYS = ("vehicles_flow_warped_occupancy_auc", "vehicles_flow_warped_occupancy_iou", "vehicles_flow_epe",
        "vehicles_observed_auc", "vehicles_observed_iou", "vehicles_occluded_auc")
GRAD_KEYS = ("ratio_flow_output", "cells_98", "max_cell", "ratio_params")


def run_config(split: dict, run: Path, form: str, seed: int, args) -> dict:
    """paper-hope-swin's config dict, shrunk in width and data, with the traced form `form`."""
    base = load_config("paper-hope-swin")
    return merge(base, {
        "out": str(run), "max_steps": args.steps, "epochs": None, "seed": seed, "log_every": args.log_every,
        "eval_every": args.eval_every, "ckpt_every": args.steps, "progress": False,
        "data": {"shards": split["train"], "val_shards": split["heldout"], "num_workers": 0},
        "model": {"grid": "challenge", "overrides": {**NARROW, **FORMS[form]}},
        "swa": {"epochs": 0},
    })


def _batches(shards: str, size: int) -> list[dict]:
    """The dataset's samples in order, collated `size` at a time (tensors only: what the model and the loss read)."""
    from occflow_data.dataset import open_dataset
    from occflow_data.torch_adapters import collate_samples

    ds = open_dataset(Path(shards))
    out = []
    for i in range(0, len(ds), size):
        b = collate_samples([ds[j] for j in range(i, min(i + size, len(ds)))])
        out.append({k: v for k, v in b.items() if isinstance(v, torch.Tensor) and k != "sdc_pose"})
    return out


def one_run(split: dict, root: str, form: str, seed: int, args) -> dict:
    """One hope-train run (in a worker process with `args.threads` torch threads)."""
    torch.set_num_threads(args.threads)
    from hope_model import create_model
    from hope_model.checkpoint import load_checkpoint
    from hope_model.training.train import train
    from hope_model.training.train_config import config_from_dict
    from hope_model.training.validation import evaluate

    run = Path(root) / f"{form}-s{seed}"
    cfg = config_from_dict(run_config(split, run, form, seed, args))
    overrides = cfg.model.overrides
    batch = _batches(split["train"], args.batch_size)[0]

    def grads(model) -> dict:
        torch.manual_seed(1000 + seed)  # the same latent sample for every form
        model.train()
        return {k: round(v, 4) for k, v in _grads(model, batch, overrides["traced_flow_floor"],
                                                  overrides.get("traced_flow_bound", "probability")).items()
                if k in GRAD_KEYS}

    torch.manual_seed(seed)  # hope-train's initial weights for this seed
    init = create_model("swin", "paper", "challenge", **overrides)
    grads_init = grads(init)
    del init

    t0, c0 = time.perf_counter(), time.process_time()
    result = train(cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ck = load_checkpoint(result.last_checkpoint)
    model = create_model(**ck["model_args"])
    model.load_state_dict(ck["model"])
    grads_end = grads(model)
    fit = evaluate(model, _batches(split["train"], 1), torch.device("cpu"),
                   lambda: torch.autocast("cpu", enabled=False))

    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [{"step": e["step"], **{k: round(e[k], 4) for k in KEYS}} for e in lines if e.get("event") == "eval"]
    logs = [{"step": r["step"], **{k: round(r[k], 4) for k in ("loss", "occupancy", "flow", "traced", "kl")}}
            for r in lines if "loss" in r and "event" not in r]
    return {"form": form, "seed": seed, "overrides": FORMS[form], "grads_init": grads_init, "grads_end": grads_end,
            "train_log": logs, "heldout": evals, "train_fit": {k: round(fit[k], 4) for k in KEYS},
            "wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "cpu_s_per_step": round(cpu / args.steps, 2)}


def summarize(runs: list[dict], steps: int) -> dict:
    """Per form: mean and range over seeds of the end figures; per seed: the forms side by side."""
    out = {}
    for form in FORMS:
        sel = [r for r in runs if r["form"] == form]
        if not sel:
            continue
        fig = {
            "heldout_" + k.removeprefix("vehicles_"): [r["heldout"][-1][k] for r in sel] for k in KEYS
        } | {
            "fit_" + k.removeprefix("vehicles_"): [r["train_fit"][k] for r in sel] for k in KEYS
        } | {
            "train_flow_term_first": [r["train_log"][0]["flow"] for r in sel],
            "train_flow_term_last": [r["train_log"][-1]["flow"] for r in sel],
            "train_traced_term_last": [r["train_log"][-1]["traced"] for r in sel],
            "train_occupancy_term_last": [r["train_log"][-1]["occupancy"] for r in sel],
            "ratio_flow_output_init": [r["grads_init"]["ratio_flow_output"] for r in sel],
            "ratio_flow_output_end": [r["grads_end"]["ratio_flow_output"] for r in sel],
            "ratio_params_init": [r["grads_init"]["ratio_params"] for r in sel],
            "ratio_params_end": [r["grads_end"]["ratio_params"] for r in sel],
        }
        out[form] = {k: {"mean": round(statistics.fmean(v), 4), "min": min(v), "max": max(v), "seeds": v}
                     for k, v in fig.items()}
        out[form]["seeds"] = [r["seed"] for r in sel]
        out[form]["steps"] = steps
    return out


def init_gradients(args) -> dict:
    """`--init-only`: the traced term's gradient against the flow term's at initialisation, per form, seed and batch.

    The paper configs' model shrunk in width (`NARROW`), train mode, on `benchmarks/traced_gradient.py`'s batches
    (the two real WOMD records as one batch, two pairs of synthetic scenes; challenge grid).
    """
    from benchmarks.traced_gradient import batches
    from hope_model import create_model

    torch.set_num_threads(args.threads)
    data = batches()
    rows = []
    for seed in args.seeds:
        torch.manual_seed(seed)
        model = create_model("swin", "paper", "challenge", **NARROW).train()
        for name, batch in data.items():
            for form in args.forms:
                o = FORMS[form]
                torch.manual_seed(1000 + seed)  # the same latent sample for every form
                g = _grads(model, batch, o["traced_flow_floor"], o.get("traced_flow_bound", "probability"))
                rows.append({"form": form, "seed": seed, "batch": name, **{k: round(g[k], 4) for k in GRAD_KEYS}})
                print(json.dumps(rows[-1]), flush=True)
    summary = {
        form: {k: [round(f([r[k] for r in rows if r["form"] == form]), 3) for f in (min, statistics.median, max)]
               for k in GRAD_KEYS}
        for form in args.forms
    }
    return {"rows": rows, "summary_min_median_max": summary, "batches": list(data)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--eval-every", type=int, default=50)
    ap.add_argument("--log-every", type=int, default=10)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--forms", nargs="+", default=list(FORMS), choices=list(FORMS))
    ap.add_argument("--synthetic", type=int, default=10, help="synthetic scenes (3/4 train, 1/4 held out)")
    ap.add_argument("--train-real", type=int, default=0, help="which real record trains (the other is held out)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once, one process each")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per run")
    ap.add_argument("--init-only", action="store_true",
                    help="no training: the gradient measures at initialisation for every form, seed and batch")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    args.batch_size = load_config("paper-hope-swin")["data"]["batch_size"]
    if args.init_only:
        t0, c0 = time.perf_counter(), time.process_time()
        res = {"args": vars(args) | {"json": str(args.json)}, "narrow": NARROW, "forms": FORMS,
               "loadavg_start": os.getloadavg(), **init_gradients(args)}
        res.update(wall_s=round(time.perf_counter() - t0, 1), cpu_s=round(time.process_time() - c0, 1),
                   loadavg_end=os.getloadavg())
        print(json.dumps({k: v for k, v in res.items() if k != "rows"}, indent=1))
        if args.json:
            args.json.write_text(json.dumps(res, indent=2))
        return
    res = {"args": vars(args) | {"json": str(args.json)}, "narrow": NARROW, "forms": FORMS,
           "recipe": {k: load_config("paper-hope-swin")[k] for k in ("optim", "data")},
           "loadavg_start": os.getloadavg(), "runs": []}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="occflow-traced-recipe-") as tmp:
        split = write_split(Path(tmp), args.synthetic, args.train_real)
        res["split"] = {k: v for k, v in split.items() if k.endswith("_ids") or k == "real_records"}
        pairs = [(f, s) for s in args.seeds for f in args.forms]
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
            futures = [pool.submit(one_run, split, tmp, f, s, args) for f, s in pairs]
            for fut in futures:
                r = fut.result()
                res["runs"].append(r)
                print(json.dumps({k: r[k] for k in ("form", "seed", "heldout", "train_fit", "grads_init",
                                                    "grads_end", "cpu_s")}), flush=True)
    res["summary"] = summarize(res["runs"], args.steps)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    res["cpu_s_total"] = round(sum(r["cpu_s"] for r in res["runs"]), 1)
    res["loadavg_end"] = os.getloadavg()
    print(json.dumps({k: v for k, v in res.items() if k != "runs"}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
