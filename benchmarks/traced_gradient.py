"""How big the traced loss's gradient into the flow is, against the flow loss's, at initialisation.

    .venv/bin/python benchmarks/traced_gradient.py [--floors 0 0.5 0.2 0.1 0.05 0.01] [--seeds 0 1 2] [--json out.json]

For each batch (the two real WOMD records, when ../shared/data/womd has them, and two pairs of synthetic scenes,
all rasterized at the challenge grid) and each initialisation seed of the `tiny` HOPE-Swin in train mode: the
gradient of the weighted traced term (500 x traced) and of the flow term (1 x smooth-L1) with respect to the
model's flow output [B, 8, 256, 256, 2] and with respect to the model's parameters. Reported per traced-flow floor
(`HopeConfig.traced_flow_floor`; 0 = the exact, unbounded gradient):

- ratio_flow_output: |d traced / d flow| / |d flow-term / d flow| (L2 norms over all cells);
- cells_98: how many cells (b, k, row, col) carry 98% of the traced term's squared norm there (of `cells` in all);
- max_cell: the largest per-cell gradient norm of the traced term, over the largest of the flow term;
- ratio_params: the same ratio of L2 norms on the parameters (what a global clip-by-norm sees).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from hope_model import create_model
from hope_model.training.losses import flow_loss, traced_loss
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema.grids import CHALLENGE
from occflow_data.schema.sample import gt_key
from occflow_data.synth import generate_scenarios
from occflow_data.torch_adapters import collate_samples

WOMD_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "womd"


def batches() -> dict[str, dict]:
    """name -> collated challenge-grid batch: 'real' (both WOMD records, if present), 'synthetic-a', 'synthetic-b'."""
    scenes = {}
    files = sorted(WOMD_DIR.glob("*.tfrecord")) if WOMD_DIR.is_dir() else []
    if files:
        from occflow_data.readers.womd import read_scenarios

        scenes["real"] = [s for f in files for s in read_scenarios(f)]
    synth = generate_scenarios(4, seed=0)
    scenes["synthetic-a"], scenes["synthetic-b"] = synth[:2], synth[2:]
    out = {}
    for name, group in scenes.items():
        b = collate_samples([rasterize_sample(s, CHALLENGE) for s in group])
        out[name] = {k: v for k, v in b.items() if isinstance(v, torch.Tensor) and k != "sdc_pose"}
    return out


def _grads(model, batch: dict, floor: float, bound: str = "probability") -> dict[str, float]:
    cfg = model.cfg.replace(traced_flow_floor=floor, traced_flow_bound=bound)
    model.zero_grad(set_to_none=True)
    out = model(batch)
    flow = out["flow"]
    obs = batch[gt_key("vehicles", "observed_occupancy")].float()
    occ = batch[gt_key("vehicles", "occluded_occupancy")].float()
    true_occ = (obs + occ).clamp(0, 1)
    origin = batch[gt_key("vehicles", "flow_origin_occupancy")].float()
    t_term = cfg.traced_weight * traced_loss(out, origin, true_occ, cfg)
    f_term = cfg.flow_weight * flow_loss(flow, batch[gt_key("vehicles", "flow")].float(), true_occ)
    params = [p for p in model.parameters() if p.requires_grad]
    g_t_flow, *g_t_par = torch.autograd.grad(t_term, [flow, *params], retain_graph=True, allow_unused=True)
    g_f_flow, *g_f_par = torch.autograd.grad(f_term, [flow, *params], allow_unused=True)

    def norm(gs):
        return float(torch.sqrt(sum((g.double() ** 2).sum() for g in gs if g is not None)))

    cell_t = g_t_flow.double().pow(2).sum(-1).flatten()  # squared norm per cell
    cell_f = g_f_flow.double().pow(2).sum(-1).flatten()
    top = torch.sort(cell_t, descending=True).values
    cum = torch.cumsum(top, 0) / top.sum().clamp_min(1e-300)
    return {
        "ratio_flow_output": float(cell_t.sum().sqrt() / cell_f.sum().sqrt()),
        "cells_98": int(torch.searchsorted(cum, torch.tensor(0.98, dtype=cum.dtype)).item()) + 1,
        "cells": int(cell_t.numel()),
        "max_cell": float(cell_t.max().sqrt() / cell_f.max().sqrt()),
        "ratio_params": norm(g_t_par) / norm(g_f_par),
        "occupied_cells": int((true_occ > 0).sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floors", type=float, nargs="+", default=[0.0, 0.5, 0.2, 0.1, 0.05, 0.01])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--variant", default="swin")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    load_start = os.getloadavg()
    data = batches()
    rows = []
    for seed in args.seeds:
        torch.manual_seed(seed)
        model = create_model(args.variant, "tiny", "challenge").train()
        for name, batch in data.items():
            for floor in args.floors:
                torch.manual_seed(1000 + seed)  # the same latent sample for every floor
                row = {"batch": name, "seed": seed, "floor": floor, **_grads(model, batch, floor)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    summary = {}
    for floor in args.floors:
        sel = [r for r in rows if r["floor"] == floor]
        summary[str(floor)] = {
            k: [round(float(np.min([r[k] for r in sel])), 3), round(float(np.median([r[k] for r in sel])), 3),
                round(float(np.max([r[k] for r in sel])), 3)]
            for k in ("ratio_flow_output", "cells_98", "max_cell", "ratio_params")
        }
    res = {"variant": args.variant, "preset": "tiny", "grid": "challenge", "batches": list(data), "rows": rows,
           "summary_min_median_max": summary, "loadavg_start": load_start, "loadavg_end": os.getloadavg()}
    print(json.dumps({k: v for k, v in res.items() if k != "rows"}, indent=2))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
