"""Parameter counts and forward time per sample of the HOPE variants (CPU, and GPU when available).

    .venv/bin/python benchmarks/model.py [--preset paper] [--grid paper] [--iters 2] [--batch 1] [--grad]
        [--max-memory-gb 16] [--json out.json]

Inference forward (eval mode, no grad) on a synthetic batch: sparse occupancy rasters and ~20k voxels per sample.
With --grad also a training step (train mode, forward + hope_loss + backward) on the same inputs plus random ground
truth. --max-memory-gb caps the process's address space (RLIMIT_AS), so a step that does not fit fails with an
out-of-memory error reported in the JSON instead of exhausting a shared machine. Peak RSS is reported per variant.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from occflow_data.schema.grids import get_grid
from hope_model import create_model, list_models
from hope_model.training.losses import hope_loss
from occflow_data.schema.grids import NUM_WAYPOINTS, OUTPUT_SIZE

PARTS = ("regnet", "swin", "sparse3d", "fusion", "bifpn", "latent", "fpn3d", "refiner", "heads")


def synthetic_inputs(grid: str, batch_size: int, voxels: int = 20000, seed: int = 0) -> dict[str, torch.Tensor]:
    """input_2d [B, 98, H, W] (5% ones), input_3d_coords [N, 4], input_3d_feats [N, 6]."""
    g = torch.Generator().manual_seed(seed)
    size = get_grid(grid).input_size
    coords = []
    for b in range(batch_size):
        flat = torch.randperm(11 * size * size, generator=g)[:voxels].sort().values
        coords.append(torch.stack([torch.full_like(flat, b), flat // size**2, flat // size % size, flat % size], 1))
    coords = torch.cat(coords).int()
    return {
        "input_2d": (torch.rand(batch_size, 98, size, size, generator=g) < 0.05).float(),
        "input_3d_coords": coords,
        "input_3d_feats": torch.rand(len(coords), 6, generator=g),
    }


def random_ground_truth(batch_size: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """gt_vehicles_* [B, 8, 256, 256(, 2)]: ~5% occupied cells, flow of a few pixels."""
    g = torch.Generator().manual_seed(seed)
    shape = (batch_size, NUM_WAYPOINTS, OUTPUT_SIZE, OUTPUT_SIZE)
    occ = {k: (torch.rand(shape, generator=g) < 0.05).float() for k in ("observed", "occluded", "flow_origin")}
    return {
        "gt_vehicles_observed_occupancy": occ["observed"],
        "gt_vehicles_occluded_occupancy": occ["occluded"] * 0.2,
        "gt_vehicles_flow_origin_occupancy": occ["flow_origin"],
        "gt_vehicles_flow": torch.randn(*shape, 2, generator=g) * 3,
    }


def peak_rss_gb() -> float:
    """Peak resident set size of this process so far, GiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def parameter_counts(model: torch.nn.Module) -> dict[str, int]:
    """Total and per-block parameter counts."""
    counts = {"total": sum(p.numel() for p in model.parameters())}
    for name in PARTS:
        part = getattr(model, name, None)
        if part is not None:
            counts[name] = sum(p.numel() for p in part.parameters())
    return counts


def _median_s_per_sample(step, batch: dict, device: torch.device, iters: int) -> float:
    """Median seconds per sample of `iters` calls of step(batch) after one warm-up (CUDA-synchronised)."""
    times = []
    for i in range(iters + 1):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        step(batch)
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i:
            times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2] / batch["input_2d"].shape[0]


@torch.no_grad()
def time_forward(model: torch.nn.Module, batch: dict, device: torch.device, iters: int) -> float:
    """Median seconds per sample of `iters` forwards after one warm-up."""
    model = model.to(device).eval()
    return _median_s_per_sample(model, {k: v.to(device) for k, v in batch.items()}, device, iters)


def time_train_step(model: torch.nn.Module, batch: dict, device: torch.device, iters: int) -> float:
    """Median seconds per sample of `iters` training steps (forward, hope_loss, backward) after one warm-up."""
    model = model.to(device).train()

    def step(b: dict) -> None:
        total, _ = hope_loss(model(b), b, model.cfg)
        total.backward()
        model.zero_grad(set_to_none=True)

    return _median_s_per_sample(step, {k: v.to(device) for k, v in batch.items()}, device, iters)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--variants", nargs="*", default=["swin", "3d"], choices=list_models())
    ap.add_argument("--no-cpu", action="store_true", help="skip the CPU timing (GPU only)")
    ap.add_argument("--grad", action="store_true", help="also time a training step (forward + loss + backward)")
    ap.add_argument("--max-memory-gb", type=float, help="address-space cap of this process (RLIMIT_AS)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.max_memory_gb:
        cap = int(args.max_memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    devices = ([] if args.no_cpu else [torch.device("cpu")]) + (
        [torch.device("cuda")] if torch.cuda.is_available() else []
    )
    report = dict(
        preset=args.preset,
        grid=args.grid,
        batch=args.batch,
        iters=args.iters,
        torch=torch.__version__,
        cpu=platform.processor() or platform.machine(),
        threads=torch.get_num_threads(),
        loadavg_start=list(os.getloadavg()),
        gpu=torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        variants={},
    )
    batch = synthetic_inputs(args.grid, args.batch)
    train_batch = dict(batch, **random_ground_truth(args.batch))
    for variant in args.variants:
        torch.manual_seed(0)
        model = create_model(variant, args.preset, args.grid)
        entry = {"parameters": parameter_counts(model), "sparse_backend": getattr(model.sparse3d, "backend", None)}
        for dev in devices:
            entry[f"forward_s_per_sample_{dev.type}"] = time_forward(model, batch, dev, args.iters)
            entry[f"forward_peak_rss_gb_{dev.type}"] = round(peak_rss_gb(), 2)
            print(variant, dev.type, "forward", entry[f"forward_s_per_sample_{dev.type}"], flush=True)
            if args.grad:
                key = f"train_step_s_per_sample_{dev.type}"
                try:
                    entry[key] = time_train_step(model, train_batch, dev, args.iters)
                except (RuntimeError, MemoryError) as e:  # out of memory under the cap
                    entry[key] = f"failed: {str(e).splitlines()[0][:200]}"
                model.zero_grad(set_to_none=True)
                entry[f"train_peak_rss_gb_{dev.type}"] = round(peak_rss_gb(), 2)
                print(variant, dev.type, "train step", entry[key], flush=True)
        entry["loadavg_end"] = list(os.getloadavg())
        report["variants"][variant] = entry
        del model
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text)


if __name__ == "__main__":
    main()
