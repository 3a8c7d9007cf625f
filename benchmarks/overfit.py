"""Overfit a `tiny` HOPE model on 4 synthetic samples (moving boxes) at the challenge grid and report observed AUC.

    .venv/bin/python benchmarks/overfit.py [--variant 3d] [--steps 300]

Covers the slow test tests/hope_model/test_overfit.py (observed AUC > 0.9 after a few hundred steps).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from occflow_data.schema.channels import VEHICLE_OCCUPANCY
from occflow_data.schema.grids import NUM_WAYPOINTS, OUTPUT_SIZE, STEPS_PER_WAYPOINT, CURRENT_STEP
from hope_model import create_model  # noqa: E402
from hope_model.losses import hope_loss
from hope_model.metrics import occupancy_flow_metrics_torch

BOX = (6, 12)  # rows, cols (output px)


def _box(canvas: torch.Tensor, row: float, col: float) -> None:
    r, c = int(round(row)), int(round(col))
    canvas[max(r, 0) : max(r + BOX[0], 0), max(c, 0) : max(c + BOX[1], 0)] = 1


def moving_boxes(num_samples: int = 4, agents: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    """Challenge-grid batch: each agent a box at constant integer velocity; history in input_2d / 3D voxels, GT future."""
    g = torch.Generator().manual_seed(seed)
    s, k = OUTPUT_SIZE, NUM_WAYPOINTS
    x2d = torch.zeros(num_samples, 98, s, s)
    obs = torch.zeros(num_samples, k, s, s)
    origin = torch.zeros(num_samples, k, s, s)
    flow = torch.zeros(num_samples, k, s, s, 2)
    for b in range(num_samples):
        for _ in range(agents):
            r0, c0 = (torch.randint(60, 180, (2,), generator=g)).tolist()
            vr, vc = (torch.randint(-3, 4, (2,), generator=g) / 10).tolist()  # px per 0.1 s step
            for t in range(CURRENT_STEP + 1):
                _box(x2d[b, VEHICLE_OCCUPANCY.start + t], r0 + vr * (t - CURRENT_STEP), c0 + vc * (t - CURRENT_STEP))
            for w in range(k):
                dt = STEPS_PER_WAYPOINT * (w + 1)
                _box(obs[b, w], r0 + vr * dt, c0 + vc * dt)
                _box(origin[b, w], r0 + vr * (dt - STEPS_PER_WAYPOINT), c0 + vc * (dt - STEPS_PER_WAYPOINT))
                m = torch.zeros(s, s)
                _box(m, r0 + vr * dt, c0 + vc * dt)
                flow[b, w][m > 0] = torch.tensor([-vc * STEPS_PER_WAYPOINT, -vr * STEPS_PER_WAYPOINT])
    occ = x2d[:, VEHICLE_OCCUPANCY]  # [B, 11, H, W]
    coords = occ.nonzero()  # (b, t, row, col), sorted
    feats = torch.zeros(len(coords), 6)
    feats[:, 0] = 1
    return {
        "input_2d": x2d,
        "input_3d_coords": coords.int(),
        "input_3d_feats": feats,
        "gt_vehicles_observed_occupancy": obs,
        "gt_vehicles_occluded_occupancy": torch.zeros_like(obs),
        "gt_vehicles_flow_origin_occupancy": origin,
        "gt_vehicles_flow": flow,
    }


@torch.no_grad()
def evaluate(model: torch.nn.Module, batch: dict) -> dict[str, float]:
    """SPEC §4 metrics of the model (eval mode) on the batch."""
    model.eval()
    out = model({k: v for k, v in batch.items() if k.startswith("input_")})
    pred = {
        "observed_occupancy": torch.sigmoid(out["observed_occupancy_logits"]),
        "occluded_occupancy": torch.sigmoid(out["occluded_occupancy_logits"]),
        "flow": out["flow"],
    }
    true = {k.removeprefix("gt_vehicles_"): v for k, v in batch.items() if k.startswith("gt_vehicles_")}
    return {k: float(v) for k, v in occupancy_flow_metrics_torch(true, pred).items()}


def run_overfit(variant: str = "3d", steps: int = 300, lr: float = 2e-3, seed: int = 0, log_every: int = 50) -> dict:
    """Train `tiny` on 4 moving-box samples for `steps` AdamW steps; returns final metrics and timings."""
    torch.manual_seed(seed)
    batch = moving_boxes(seed=seed)
    model = create_model(variant, "tiny", "challenge")
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.01)
    history = []
    t0 = time.perf_counter()
    for step in range(1, steps + 1):
        model.train()
        total, parts = hope_loss(model(batch), batch, model.cfg)
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        if step % log_every == 0 or step == steps:
            history.append(dict(step=step, loss=parts["total"], **evaluate(model, batch)))
            print(json.dumps(history[-1]), flush=True)
    return dict(variant=variant, steps=steps, seconds=time.perf_counter() - t0, final=history[-1], history=history)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="3d")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--lr", type=float, default=2e-3)
    args = ap.parse_args()
    res = run_overfit(args.variant, args.steps, args.lr)
    print(json.dumps({k: v for k, v in res.items() if k != "history"}))


if __name__ == "__main__":
    main()
