"""Parameter counts and forward time per sample of the HOPE variants (CPU, and GPU when available).

    .venv/bin/python benchmarks/model.py [--preset paper] [--grid paper] [--iters 2] [--batch 1] [--json out.json]

Inference forward (eval mode, no grad) on a synthetic batch: sparse occupancy rasters and ~20k voxels per sample.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo's packages, also from a bare checkout

from occflow_data.schema.grids import get_grid  # noqa: E402
from hope_model import create_model, list_models  # noqa: E402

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


def parameter_counts(model: torch.nn.Module) -> dict[str, int]:
    """Total and per-block parameter counts."""
    counts = {"total": sum(p.numel() for p in model.parameters())}
    for name in PARTS:
        part = getattr(model, name, None)
        if part is not None:
            counts[name] = sum(p.numel() for p in part.parameters())
    return counts


@torch.no_grad()
def time_forward(model: torch.nn.Module, batch: dict, device: torch.device, iters: int) -> float:
    """Median seconds per sample of `iters` forwards after one warm-up."""
    model = model.to(device).eval()
    batch = {k: v.to(device) for k, v in batch.items()}
    times = []
    for i in range(iters + 1):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        model(batch)
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i:
            times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2] / batch["input_2d"].shape[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--grid", default="paper")
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--variants", nargs="*", default=list_models())
    ap.add_argument("--no-cpu", action="store_true", help="skip the CPU timing (GPU only)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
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
        gpu=torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        variants={},
    )
    batch = synthetic_inputs(args.grid, args.batch)
    for variant in args.variants:
        torch.manual_seed(0)
        model = create_model(variant, args.preset, args.grid)
        entry = {"parameters": parameter_counts(model), "sparse_backend": getattr(model.sparse3d, "backend", None)}
        for dev in devices:
            entry[f"forward_s_per_sample_{dev.type}"] = time_forward(model, batch, dev, args.iters)
            print(variant, dev.type, entry[f"forward_s_per_sample_{dev.type}"], flush=True)
        report["variants"][variant] = entry
        del model
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text)


if __name__ == "__main__":
    main()
