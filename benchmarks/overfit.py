"""Overfit a `tiny` HOPE on 4 synthetic scenes at the challenge grid and report the observed AUC in eval mode.

    .venv/bin/python benchmarks/overfit.py [--variant swin] [--steps 300] [--lr 3e-3] [--threads 1] [--json out.json]

Training is hope-train's recipe (report: AdamW, weight decay 0.01, cosine annealing):
`hope_model.training.schedule.lr_at` from `lr` to 0 over `steps`, gradients clipped to norm 1 (`OptimConfig.grad_clip`),
the default loss.

Samples are real pipeline samples: `occflow_data.synth.generate_scenarios(4, seed)` rasterized by `rasterize_sample`
at the challenge grid and collated by `collate_samples`, all four in every step (one batch, so BatchNorm's running
statistics converge to that batch's statistics). Metrics are `occflow_data.metrics.compute_occupancy_flow_metrics`
of the eval-mode model (BatchNorm running statistics, the latent's present mean: what inference does), and, to show
the latent's train/eval gap, of the same model using the future (posterior) mean, which sees the ground truth.
Also times the training steps. Covers the slow test tests/hope_model/training/test_overfit.py (observed AUC > 0.9).
`--set traced_flow_gradient=false` trains with the traced loss detached from the flow (the default lets it reach
the flow, bounded per cell by `traced_flow_floor`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from hope_model import create_model
from hope_model.training.losses import hope_loss
from hope_model.training.schedule import LrSchedule, lr_at
from hope_model.training.train_config import OptimConfig
from occflow_data.metrics import compute_occupancy_flow_metrics
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema.grids import CHALLENGE
from occflow_data.synth import generate_scenarios
from occflow_data.torch_adapters import collate_samples

GT_PREFIX = "gt_vehicles_"


def scene_batch(num_scenes: int = 4, seed: int = 0) -> dict[str, torch.Tensor]:
    """Collated challenge-grid samples of `num_scenes` synthetic scenes: input_2d, input_3d_*, gt_vehicles_*."""
    samples = [rasterize_sample(s, CHALLENGE) for s in generate_scenarios(num_scenes, seed)]
    batch = collate_samples(samples)
    return {k: v for k, v in batch.items() if isinstance(v, torch.Tensor) and k != "sdc_pose"}


@torch.no_grad()
def evaluate(model: torch.nn.Module, batch: dict, posterior: bool = False) -> dict[str, float]:
    """SPEC §4 metrics of the eval-mode model on `batch`; `posterior` uses the latent's future mean instead."""
    model.eval()
    if model.latent is not None:
        model.latent.posterior_mean_at_eval = posterior
    try:
        out = model(batch if posterior else {k: v for k, v in batch.items() if k.startswith("input_")})
    finally:
        if model.latent is not None:
            model.latent.posterior_mean_at_eval = False
    pred = {
        "observed_occupancy": torch.sigmoid(out["observed_occupancy_logits"]).numpy(),
        "occluded_occupancy": torch.sigmoid(out["occluded_occupancy_logits"]).numpy(),
        "flow": out["flow"].contiguous().numpy(),
    }
    true = {k.removeprefix(GT_PREFIX): v.numpy() for k, v in batch.items() if k.startswith(GT_PREFIX)}
    return compute_occupancy_flow_metrics(true, pred)


def run_overfit(
    variant: str = "swin",
    steps: int = 300,
    lr: float = 3e-3,
    seed: int = 0,
    num_scenes: int = 4,
    log_every: int = 25,
    **overrides,
) -> dict:
    """Train `tiny` on `num_scenes` scenes for `steps` AdamW steps (cosine from `lr`); returns metrics and timings.

    Returns:
        dict with variant, steps, seconds_per_step (median), history (step, loss parts, eval-mode observed AUC and
        soft IoU, the same with the posterior mean), final (all metrics of the last evaluation), final_posterior.
    """
    torch.manual_seed(seed)
    batch = scene_batch(num_scenes, seed)
    model = create_model(variant, "tiny", "challenge", **overrides)
    optim = OptimConfig(lr=lr)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=optim.weight_decay, betas=optim.betas)
    schedule = LrSchedule(base_lr=lr, max_steps=steps)
    history, step_s = [], []
    final = final_post = {}
    for step in range(1, steps + 1):
        model.train()
        t0 = time.perf_counter()
        for group in opt.param_groups:
            group["lr"] = lr_at(step - 1, schedule)
        total, parts = hope_loss(model(batch), batch, model.cfg)
        opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), optim.grad_clip)
        opt.step()
        step_s.append(time.perf_counter() - t0)
        if step % log_every == 0 or step == steps:
            final = evaluate(model, batch)
            final_post = evaluate(model, batch, posterior=True) if model.latent is not None else final
            row = dict(step=step, **{k: round(v, 4) for k, v in parts.items()})
            row.update(
                observed_auc=round(final["vehicles_observed_auc"], 4),
                observed_iou=round(final["vehicles_observed_iou"], 4),
                flow_warped_auc=round(final["vehicles_flow_warped_occupancy_auc"], 4),
                flow_epe=round(final["vehicles_flow_epe"], 3),
                observed_auc_posterior=round(final_post["vehicles_observed_auc"], 4),
                seconds_per_step=round(float(np.median(step_s[-log_every:])), 3),
            )
            history.append(row)
            print(json.dumps(row), flush=True)
    return dict(
        variant=variant,
        steps=steps,
        lr=lr,
        num_scenes=num_scenes,
        overrides=overrides,
        threads=torch.get_num_threads(),
        seconds_per_step=float(np.median(step_s)),
        history=history,
        final=final,
        final_posterior=final_post,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="swin")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--log-every", type=int, default=25)
    ap.add_argument(
        "--set", nargs="*", default=[], metavar="FIELD=JSON", help="HopeConfig overrides, e.g. latent=false"
    )
    ap.add_argument("--threads", type=int, help="torch threads (default: torch's); 1 is steadier on a loaded machine")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    overrides = {k: json.loads(v) for k, v in (a.split("=", 1) for a in args.set)}
    load_start = os.getloadavg()
    res = run_overfit(args.variant, args.steps, args.lr, num_scenes=args.scenes, log_every=args.log_every, **overrides)
    res["loadavg_start"], res["loadavg_end"] = load_start, os.getloadavg()
    text = json.dumps({k: v for k, v in res.items() if k != "history"}, indent=2)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
