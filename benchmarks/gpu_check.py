"""GPU readiness of HOPE in one run (under 8 minutes on one GPU): the paper presets train, shard and predict.

    .venv/bin/python benchmarks/gpu_check.py [--json gpu_check.json]            # on a CUDA machine
    .venv/bin/python benchmarks/gpu_check.py --device cpu --tiny --steps 1      # the CPU rehearsal (a test runs it)

Parts (each reported, with its error if it fails; the exit status is 1 if any failed):

1. env: torch, CUDA, the device, bf16 support, the spconv package.
2. train_<variant> for HOPE-Swin and HOPE-3D: the paper preset on the paper grid (`--tiny`: the tiny preset on the
   challenge grid) on rasterized synthetic scenes, batch `--batch` (default: the paper configs' 2), AdamW,
   hope_loss as hope-train runs it (forward under bf16 autocast, the loss in float32 outside it), channels_last on
   CUDA. First the loss of the initial weights under autocast against float32 (TF32 off), same batch and latent
   sample: equal within `--loss-rtol` (default 0.02: bf16 keeps 8 significant bits, 0.4% a rounding; on a CPU the
   tiny preset's bf16 loss is within 0.1% of float32 and two bf16 kernel paths differ by 0.6%; the margin is for
   the paper preset's depth). Then `--warmup` untimed and `--steps` timed optimizer steps: median step time,
   samples/s, peak memory (torch.cuda.max_memory_allocated; CPU: peak RSS), losses finite — printed beside the
   estimates of benchmarks/gpu_estimate.json (the paper presets' time and memory from counted FLOPs, ops and saved
   activations, docs/MODEL.md). On a CPU the steps run in the default layout (as hope-train does there: oneDNN's
   AVX-512 backward of a strided 1x1 convolution in channels_last segfaults on some CPUs) and channels_last is
   checked by a forward pass against the default layout's.
3. spconv_vs_dense: the paper sparse 3D encoder with the spconv backend against the dense masked emulation, the
   same weights and voxels (a batch of rasterized scenes), fp32 without TF32: the five stage outputs equal within
   tolerance (skipped, with the reason, where spconv or CUDA is missing).
4. ddp: `torchrun --nproc_per_node=2 -m hope_model.cli train` for one step of the tiny model, NCCL on 2 GPUs (on
   one GPU NCCL cannot run two ranks: skipped with the reason), gloo on the CPU; both ranks end with equal weights.
5. predict_tta: `hope-predict --tta` with the checkpoint of part 2's HOPE-Swin on rasterized scenes: the
   submission files are written; wall time.

It ends with one summary table (also in the JSON as "summary") and the total wall time against `--budget-s`.
Nothing is downloaded. The paper preset's SwinV2-T starts from random weights unless `--pretrained FILE` is given
(timing does not depend on it). Figures go to docs/BENCHMARKS.md with the GPU's name.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the repo's packages, also from a bare checkout

from benchmarks.gpu_estimate import estimate, peak_gib_at, step_s_at  # noqa: E402
from hope_model import create_model  # noqa: E402
from hope_model.checkpoint import save_checkpoint  # noqa: E402
from hope_model.config_files import load_config  # noqa: E402
from hope_model.training.interval import peak_memory_mb  # noqa: E402
from hope_model.training.losses import hope_loss  # noqa: E402
from occflow_data.raster.config import RasterConfig  # noqa: E402
from occflow_data.raster.sample import rasterize_sample  # noqa: E402
from occflow_data.schema.grids import get_grid  # noqa: E402
from occflow_data.dataset import write_dataset  # noqa: E402
from occflow_data.synth import generate_scenarios  # noqa: E402
from occflow_data.torch_adapters import collate_samples  # noqa: E402

ESTIMATES = REPO / "benchmarks" / "gpu_estimate.json"
PAPER_BATCH = load_config("paper-hope-swin")["data"]["batch_size"]


def scene_samples(grid: str, n: int, seed: int = 0) -> list[dict]:
    """`n` synthetic scenes rasterized at `grid` (2D, 3D and vehicle ground truth)."""
    return [rasterize_sample(s, get_grid(grid), RasterConfig()) for s in generate_scenarios(n, seed=seed)]


def to_batch(samples: list[dict], device: torch.device) -> dict:
    b = collate_samples(samples)
    return {k: v.to(device) for k, v in b.items() if torch.is_tensor(v) and k != "sdc_pose"}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def part_env(device: torch.device) -> dict:
    from hope_model.model.sparse import spconv_available

    from importlib.metadata import distributions

    spconv_pkgs = sorted(f"{d.metadata['Name']} {d.version}" for d in distributions()
                         if (d.metadata["Name"] or "").lower().startswith(("spconv", "cumm")))
    env = {"torch": torch.__version__, "python": platform.python_version(), "device": str(device),
           "cuda_available": torch.cuda.is_available(), "spconv": spconv_available(), "spconv_packages": spconv_pkgs,
           "cpu": platform.processor() or platform.machine(), "threads": torch.get_num_threads()}
    if device.type == "cuda":
        env.update(gpu=torch.cuda.get_device_name(device), cuda=torch.version.cuda,
                   capability=list(torch.cuda.get_device_capability(device)), gpus=torch.cuda.device_count(),
                   bf16=torch.cuda.is_bf16_supported(),
                   memory_gb=round(torch.cuda.get_device_properties(device).total_memory / 2**30, 1))
    return env


def estimate_for(variant: str, preset: str, batch: int) -> dict | None:
    """benchmarks/gpu_estimate.json's figures for the paper preset at `batch` (None for other presets)."""
    if preset != "paper" or not ESTIMATES.is_file():
        return None
    counts = json.loads(ESTIMATES.read_text())["variants"].get(variant, {}).get("counts")
    if counts is None:
        return None
    est = estimate(counts)
    return {"gpu": est["gpu"], "step_s": step_s_at(est, batch), "peak_gib": peak_gib_at(est, batch),
            "batch_that_fits": est["batch_that_fits"]}


def loss_of(model, batch: dict, amp_dtype, device: torch.device, seed: int = 123) -> dict[str, float]:
    """The loss parts of one forward pass (train mode, no grad), the latent sample fixed by `seed`."""
    torch.manual_seed(seed)
    with torch.no_grad():
        with torch.autocast(device.type, dtype=amp_dtype or torch.float32, enabled=amp_dtype is not None):
            outputs = model(batch)
        return hope_loss(outputs, batch, model.cfg)[1]


def rel_diff(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


def part_train(variant: str, args, device: torch.device, samples: list[dict]) -> tuple[dict, dict]:
    """The precision check and timed optimizer steps of one variant; returns the figures and a checkpoint state."""
    preset, grid = ("tiny", "challenge") if args.tiny else ("paper", "paper")
    overrides = {"swin_pretrained_file": args.pretrained} if args.pretrained and variant == "swin" else {}
    torch.manual_seed(0)
    model = create_model(variant, preset, grid, **overrides).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=2.5e-4, weight_decay=0.01)
    batch = to_batch(samples[: args.batch], device)
    amp_dtype = torch.bfloat16 if args.amp else None
    out = {"preset": preset, "grid": grid, "batch": args.batch,
           "amp": None if amp_dtype is None else str(amp_dtype).replace("torch.", "")}

    # the loss under autocast against float32, the same weights, batch and latent sample (TF32 off for the latter)
    tf32 = (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32)
    torch.backends.cuda.matmul.allow_tf32 = torch.backends.cudnn.allow_tf32 = False
    try:
        fp32 = loss_of(model, batch, None, device)
    finally:
        torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32 = tf32
    amp = loss_of(model, batch, amp_dtype, device) if amp_dtype is not None else fp32
    diff = rel_diff(amp["total"], fp32["total"])
    out.update(loss_fp32=round(fp32["total"], 4), loss_amp=round(amp["total"], 4), loss_rel_diff=round(diff, 5),
               loss_rtol=args.loss_rtol,
               loss_parts_rel_diff={k: round(rel_diff(amp[k], fp32[k]), 4) for k in ("occupancy", "flow", "traced")})
    if diff > args.loss_rtol:
        raise RuntimeError(f"the {out['amp']} loss {amp['total']:.6g} differs from float32's {fp32['total']:.6g} by "
                           f"{diff:.2%} (> {args.loss_rtol:.0%}); parts {amp} vs {fp32}")

    # channels_last: the timed steps run in it on CUDA; a CPU checks one forward in it against the default layout
    train_layout = args.channels_last and device.type == "cuda"
    if args.channels_last:
        default = amp
        model.to_channels_last()
        batch["input_2d"] = batch["input_2d"].contiguous(memory_format=torch.channels_last)
        cl = loss_of(model, batch, amp_dtype, device)
        out["channels_last_rel_diff"] = round(rel_diff(cl["total"], default["total"]), 5)
        if out["channels_last_rel_diff"] > args.loss_rtol:
            raise RuntimeError(f"channels_last changes the loss by {out['channels_last_rel_diff']:.2%}")
        if not train_layout:  # back to the default layout for the CPU's steps
            for p in model.parameters():
                p.data = p.data.contiguous()
            batch["input_2d"] = batch["input_2d"].contiguous()
    out["channels_last"] = "train" if train_layout else ("forward" if args.channels_last else False)

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    autocast = functools.partial(torch.autocast, device.type, dtype=amp_dtype or torch.float32,
                                 enabled=amp_dtype is not None)
    times, losses = [], []
    for i in range(args.warmup + args.steps):
        _sync(device)
        t0 = time.perf_counter()
        with autocast():
            outputs = model(batch)
        total, parts = hope_loss(outputs, batch, model.cfg)  # float32, outside autocast, as in hope-train
        total.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        _sync(device)
        if i >= args.warmup:
            times.append(time.perf_counter() - t0)
            losses.append(parts["total"])
    mem, measure = peak_memory_mb(device)
    step_s = statistics.median(times)
    out.update({
        "steps_timed": len(times),
        "step_s_median": round(step_s, 4),
        "step_s_min": round(min(times), 4),
        "samples_per_s": round(args.batch / step_s, 3),
        "peak_memory_mb": round(mem, 1),
        "memory_measure": measure,
        "parameters_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
        "sparse_backend": getattr(model.sparse3d, "backend", None),
        "losses": [round(x, 3) for x in losses],
        "losses_finite": all(math.isfinite(x) for x in losses),
        "pretrained": bool(overrides),
        "estimate": estimate_for(variant, preset, args.batch),
    })
    state = {"model": {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()},
             "model_args": {"variant": variant, "preset": preset, "grid": grid}, "step": len(times) + args.warmup}
    if not out["losses_finite"]:
        raise RuntimeError(f"non-finite training loss: {losses}")
    return out, state


def part_spconv(args, device: torch.device, samples: list[dict]) -> dict:
    from hope_model.model.encoders import Sparse3DEncoder
    from hope_model.model.sparse import spconv_available

    if not spconv_available():
        return {"skipped": "spconv is not importable (pip install spconv-cu12x on a CUDA machine)"}
    if device.type != "cuda":
        return {"skipped": "spconv runs on CUDA only"}
    from hope_model.model.config import HopeConfig

    grid = get_grid("challenge" if args.tiny else "paper")
    shape = (11, grid.input_size, grid.input_size)
    channels = HopeConfig().sparse_channels
    batch = to_batch(samples[: args.batch], device)
    coords, feats = batch["input_3d_coords"], batch["input_3d_feats"].float()
    torch.manual_seed(0)
    dense = Sparse3DEncoder(6, channels, shape, "dense").to(device).eval()
    sparse = Sparse3DEncoder(6, channels, shape, "spconv").to(device).eval()
    sparse.load_state_dict(dense.state_dict())
    tf32 = (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32)
    torch.backends.cuda.matmul.allow_tf32 = torch.backends.cudnn.allow_tf32 = False
    try:
        with torch.no_grad():
            _sync(device)
            t0 = time.perf_counter()
            want = dense(coords, feats, args.batch)
            _sync(device)
            t1 = time.perf_counter()
            got = sparse(coords, feats, args.batch)
            _sync(device)
            t2 = time.perf_counter()
    finally:
        torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32 = tf32
    diffs = [float((g - w).abs().max() / w.abs().max().clamp_min(1e-12)) for g, w in zip(got, want)]
    ok = all(d <= args.spconv_rtol for d in diffs)
    if not ok:
        raise RuntimeError(f"spconv differs from the dense emulation: max relative differences per stage {diffs}")
    return {"voxels": int(coords.shape[0]), "max_rel_diff_per_stage": diffs, "rtol": args.spconv_rtol,
            "dense_s": round(t1 - t0, 4), "spconv_s": round(t2 - t1, 4)}


def part_ddp(args, device: torch.device, work: Path) -> dict:
    if device.type == "cuda" and torch.cuda.device_count() < 2:
        return {"skipped": f"NCCL needs one GPU per rank: {torch.cuda.device_count()} GPU here (2 ranks on one GPU "
                           "fail with 'Duplicate GPU detected')"}
    shards = write_dataset(work / "ddp", "zarr", scene_samples("challenge", 2, seed=5), get_grid("challenge"),
                           RasterConfig().to_metadata(), 2, "gpu_check")
    run = work / "ddp_run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", "-m", "hope_model.cli",
           "train", "--shards", str(shards), "--max-steps", "1", "--batch-size", "1", "--out", str(run),
           "--device", device.type, "--log-every", "1", "--ckpt-every", "1", "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=args.ddp_timeout, cwd=REPO)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"torchrun exited {proc.returncode}: {(proc.stdout + proc.stderr)[-2000:]}")
    done = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()][-1]
    hashes = done["weights_sha256"]
    if len(hashes) != 2 or hashes[0] != hashes[1]:
        raise RuntimeError(f"ranks ended with different weights: {hashes}")
    return {"backend": "nccl" if device.type == "cuda" else "gloo", "ranks": 2, "steps": done["step"],
            "equal_weights": True, "wall_s": round(wall, 1)}


def part_predict(args, device: torch.device, work: Path, state: dict) -> dict:
    grid = state["model_args"]["grid"]
    ckpt = save_checkpoint(work / "swin.pt", state)
    n = args.predict_scenes
    shards = write_dataset(work / "test", "zarr", scene_samples(grid, n, seed=9), get_grid(grid),
                           RasterConfig().to_metadata(), 2, "gpu_check")
    sub = work / "sub"
    cmd = [sys.executable, "-m", "hope_model.cli", "predict", "--checkpoint", str(ckpt), "--shards", str(shards),
           "--out", str(sub), "--tta", "--device", device.type, "--batch-size", "1", "--quiet"]
    if device.type == "cuda" and args.amp:
        cmd.append("--amp")
    t0 = time.perf_counter()
    env = {**os.environ, **({"OMP_NUM_THREADS": str(args.threads)} if args.threads else {})}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=args.predict_timeout, cwd=REPO)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"hope-predict exited {proc.returncode}: {(proc.stdout + proc.stderr)[-2000:]}")
    files = sorted(p.name for p in sub.iterdir())
    if not files:
        raise RuntimeError("hope-predict wrote no submission file")
    return {"scenes": n, "tta": True, "files": files, "wall_s": round(wall, 1)}


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (torchrun, hope-predict)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _run(name: str, fn, report: dict) -> object:
    t0, c0 = time.perf_counter(), _cpu_s()
    try:
        result = fn()
        extra = None
        if isinstance(result, tuple):
            result, extra = result
        report["parts"][name] = {"ok": True, **result, "part_wall_s": round(time.perf_counter() - t0, 1),
                                 "part_cpu_s": round(_cpu_s() - c0, 1)}
        print(f"{name}: {json.dumps(report['parts'][name])[:400]}", flush=True)
        return extra
    except Exception as e:
        report["parts"][name] = {"ok": False, "error": f"{type(e).__name__}: {e}"[:3000],
                                 "traceback": traceback.format_exc()[-3000:]}
        print(f"{name}: FAILED {type(e).__name__}: {str(e)[:400]}", flush=True)
        return None


def _range(r: list[float] | None, fmt: str = "{:.2f}") -> str:
    return "-" if not r else "-".join(fmt.format(x) for x in r)


def summary_rows(report: dict) -> list[list[str]]:
    """One row per part: name, status, and its figures (measured, with the estimates beside them)."""
    rows = [["part", "status", "figures"]]
    for name, p in report["parts"].items():
        status = "skipped" if p.get("skipped") else ("ok" if p.get("ok") else "FAILED")
        if not p.get("ok"):
            fig = p.get("error", "")[:160]
        elif p.get("skipped"):
            fig = p["skipped"]
        elif name == "env":
            fig = (f"{p.get('gpu', p['cpu'])}, torch {p['torch']}, CUDA {p.get('cuda', '-')}, "
                   f"spconv {', '.join(p['spconv_packages']) or 'absent'}")
        elif name.startswith("train_"):
            est = p.get("estimate") or {}
            gib = p["peak_memory_mb"] / 1024
            fig = (f"batch {p['batch']}: step {p['step_s_median']:.3f} s (estimate {_range(est.get('step_s'))}), "
                   f"{p['samples_per_s']:.2f} samples/s, peak {gib:.1f} GiB {p['memory_measure']} "
                   f"(estimate {est.get('peak_gib', '-')}, fits batch {est.get('batch_that_fits', '-')}), "
                   f"{p['amp'] or 'fp32'} loss vs fp32 {p['loss_rel_diff']:.2%} (tol {p['loss_rtol']:.0%}), "
                   f"channels_last {p['channels_last']}")
        elif name == "spconv_vs_dense":
            fig = (f"{p['voxels']} voxels, max rel diff {max(p['max_rel_diff_per_stage']):.1e} (tol {p['rtol']}), "
                   f"dense {p['dense_s']} s, spconv {p['spconv_s']} s")
        elif name == "ddp":
            fig = f"{p['backend']}, {p['ranks']} ranks, {p['steps']} step, equal weights, {p['wall_s']} s"
        elif name == "predict_tta":
            fig = f"{p['scenes']} scenes with TTA, {len(p['files'])} files, {p['wall_s']} s"
        else:
            fig = ""
        rows.append([name, status, fig])
    rows.append(["total", "ok" if report["ok"] else "FAILED",
                 f"{report['wall_s']} s wall (budget {report['budget_s']} s"
                 f"{', OVER' if report['wall_s'] > report['budget_s'] else ''})"])
    return rows


def format_table(rows: list[list[str]]) -> str:
    w0, w1 = (max(len(r[i]) for r in rows) for i in (0, 1))
    return "\n".join(f"{r[0]:<{w0}}  {r[1]:<{w1}}  {r[2]}" for r in rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--tiny", action="store_true", help="tiny preset, challenge grid (the CPU rehearsal)")
    ap.add_argument("--batch", type=int, default=PAPER_BATCH, help="samples per step [default: the paper configs']")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--amp", action=argparse.BooleanOptionalAction, default=None,
                    help="bf16 autocast [default: on for CUDA, off on the CPU]")
    ap.add_argument("--channels-last", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--variants", nargs="+", default=["swin", "3d"])
    ap.add_argument("--skip", nargs="*", default=[], choices=["spconv", "ddp", "predict"])
    ap.add_argument("--pretrained", help="SwinV2-T ImageNet-1K checkpoint file (optional; timing does not need it)")
    ap.add_argument("--spconv-rtol", type=float, default=1e-3)
    ap.add_argument("--loss-rtol", type=float, default=0.02, help="autocast loss against float32 (relative)")
    ap.add_argument("--predict-scenes", type=int, default=2)
    ap.add_argument("--budget-s", type=float, default=480.0, help="the wall time this check is meant to fit in")
    ap.add_argument("--ddp-timeout", type=int, default=240)
    ap.add_argument("--predict-timeout", type=int, default=240)
    ap.add_argument("--threads", type=int, help="torch threads here and in the subprocesses [default: torch's]")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    device = torch.device(args.device)
    threads = torch.get_num_threads()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.amp is None:
        args.amp = device.type == "cuda"
    report = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
              "loadavg_start": list(os.getloadavg()), "parts": {}}
    t_start = time.perf_counter()
    report["parts"]["env"] = {"ok": True, **part_env(device)}
    samples = scene_samples("challenge" if args.tiny else "paper", max(args.batch, 2))
    states = {}
    for variant in args.variants:
        states[variant] = _run(f"train_{variant}", lambda v=variant: part_train(v, args, device, samples), report)
        if device.type == "cuda":
            torch.cuda.empty_cache()
    with tempfile.TemporaryDirectory(prefix="occflow-gpu-check-") as tmp:
        work = Path(tmp)
        if "spconv" not in args.skip:
            _run("spconv_vs_dense", lambda: part_spconv(args, device, samples), report)
        if "ddp" not in args.skip:
            _run("ddp", lambda: part_ddp(args, device, work), report)
        if "predict" not in args.skip:
            state = states.get("swin") or next((s for s in states.values() if s), None)
            if state is None:
                report["parts"]["predict_tta"] = {"ok": False, "error": "no trained model to predict with"}
            else:
                _run("predict_tta", lambda: part_predict(args, device, work, state), report)
    report["wall_s"] = round(time.perf_counter() - t_start, 1)
    report["budget_s"] = args.budget_s
    report["loadavg_end"] = list(os.getloadavg())
    report["ok"] = all(p.get("ok") for p in report["parts"].values())
    report["summary"] = summary_rows(report)
    torch.set_num_threads(threads)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    print(format_table(report["summary"]), flush=True)
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
