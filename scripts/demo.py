"""`make demo`: the whole product end to end on embedded synthetic scenes, no download.

Synthetic WOMD scenes -> paper- and challenge-preset shards -> validation -> a picture of a sample -> a tiny HOPE
trained for a few steps -> a challenge submission with test-time augmentation -> its metrics -> pictures of the
predictions. `--full` (make demo-full) trains longer on more scenes and also runs examples/train_small_model.py
(a plain-PyTorch model of your own). Every step runs the real command-line tool, as a person would, and the demo
prints what each step shows and where its output is.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import time
from pathlib import Path

from occflow_data.metrics import METRIC_NAMES

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
# One torch thread a process unless the user says otherwise: on a 2-core machine where anything else runs, two
# threads fight over the cores (50 training steps: 196 s wall with 2 threads, 129 s with 1, at load 2.5-4).
_ENV = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
QUICK = {"scenarios": 8, "steps": 50, "workers": 1, "render": 1}
FULL = {"scenarios": 24, "steps": 200, "workers": 2, "render": 4}


def _run(step: str, shows: str, argv: list[str], log: Path, capture: Path | None = None) -> str:
    """Run one CLI step, teeing its output to a log; stop the demo with the log's tail if it fails."""
    print(f"\n== {step}\n   ({shows})\n$ {shlex.join(argv)}", flush=True)
    t0, cpu0 = time.perf_counter(), _children_cpu()
    with log.open("a") as f:
        f.write(f"\n== {step}\n$ {shlex.join(argv)}\n")
        f.flush()
        proc = subprocess.run(argv, capture_output=True, text=True, env=_ENV)
        f.write(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-20:])
        raise SystemExit(f"demo step '{step}' failed (exit {proc.returncode}):\n{tail}\nfull log: {log}")
    if capture is not None:
        capture.write_text(proc.stdout)
    else:
        for line in proc.stdout.strip().splitlines()[-12:]:
            print(f"   {line}")
    print(f"   ({time.perf_counter() - t0:.1f} s, {_children_cpu() - cpu0:.1f} s CPU)", flush=True)
    return proc.stdout


def _children_cpu() -> float:
    """CPU seconds (user + system) of every finished child process so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def build_parser() -> argparse.ArgumentParser:
    """The demo's options."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("demo_out"))
    ap.add_argument("--full", action="store_true",
                    help=f"the longer variant: {FULL['scenarios']} scenes, {FULL['steps']} training steps, and the "
                         "bring-your-own-model example")
    ap.add_argument("--scenarios", type=int, default=None,
                    help=f"synthetic scenes in all, split over 2 files (default {QUICK['scenarios']}, "
                         f"--full {FULL['scenarios']})")
    ap.add_argument("--steps", type=int, default=None,
                    help=f"training steps of the tiny HOPE (default {QUICK['steps']}, --full {FULL['steps']})")
    ap.add_argument("--workers", type=int, default=None,
                    help="rasterize worker processes (default 1: inline, quickest for a few scenes; --full 2)")
    return ap


def _clear_run(run_dir: Path) -> None:
    """Remove the files of the demo's own earlier training run (exactly the names hope-train writes), so a second
    `make demo` trains anew: hope-train refuses to write a new run over another one."""
    from hope_model.training.preflight import RUN_FILE_PATTERNS, RUN_FILES

    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for pattern in RUN_FILE_PATTERNS:
        for p in run_dir.glob(pattern):
            p.unlink()


def main(argv: list[str] | None = None) -> int:
    """Run the demo into --out."""
    args = build_parser().parse_args(argv)
    preset = FULL if args.full else QUICK
    scenarios = args.scenarios or preset["scenarios"]
    steps = args.steps or preset["steps"]
    workers = args.workers or preset["workers"]

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    log = out / "demo.log"
    log.write_text("")
    occ = str(BIN / "occflow-data")
    t_start = time.perf_counter()

    raw = out / "womd"
    raw.mkdir(exist_ok=True)
    per_file = max(1, scenarios // 2)
    for i, fmt in enumerate(("scenario", "tf_example")):
        name = ("training" if fmt == "scenario" else "training_tfexample") + f".tfrecord-{i:05d}-of-00002"
        _run(f"synthetic WOMD file {i + 1}/2", f"{per_file} WOMD-like scenes as {fmt} records, as Waymo ships them",
             [occ, "synth", "--out", str(raw / name), "--scenarios", str(per_file), "--seed", str(i), "--format", fmt],
             log)
    inputs = sorted(str(p) for p in raw.iterdir())

    paper = out / "shards_paper_zarr"
    chal = out / "shards_challenge_wds"
    _run("rasterize at the paper preset, zarr v3",
         "the HOPE inputs: 98-channel 2D raster and sparse 3D voxels over 120 m at 6.4 px/m, ground truth on the 80 m "
         "challenge grid",
         [occ, "rasterize", *inputs, "--out", str(paper), "--format", "zarr", "--grid", "paper",
          "--workers", str(workers), "--samples-per-shard", "4"], log)
    _run("rasterize at the challenge preset, webdataset",
         "the same scenes on the 256 x 256 challenge grid, as tar shards any webdataset reader streams",
         [occ, "rasterize", *inputs, "--out", str(chal), "--format", "webdataset", "--grid", "challenge",
          "--workers", str(workers), "--samples-per-shard", "4"], log)
    _run("validate both datasets", "every checksum, sample and manifest row re-read; exit 1 names any fault",
         [occ, "validate", str(paper)], log)
    _run("validate both datasets (challenge preset)", "the same for the webdataset shards",
         [occ, "validate", str(chal)], log)
    pics = out / "pictures"
    pics.mkdir(exist_ok=True)
    _run("inspect and draw one paper-preset sample",
         "counts, grid and schema from the metadata; the picture: every input group with units, the 3D input, the "
         "ground truth at the 8 waypoints",
         [occ, "inspect", str(paper), "--render", str(pics / "sample_paper.png")], log)

    run_dir = out / "run_tiny_swin"
    _clear_run(run_dir)
    _run(f"train a tiny HOPE-Swin for {steps} steps on the challenge-preset shards",
         "hope-train streaming the shards: metrics.jsonl, last.pt and best.pt in the run directory",
         [str(BIN / "hope-train"), "--shards", str(chal), "--val-shards", str(chal), "--variant", "swin",
          "--preset", "tiny", "--max-steps", str(steps), "--out", str(run_dir), "--eval-every", str(steps),
          "--max-eval-samples", "4",
          "--lr", "3e-3"],  # the tiny model's rate (benchmarks/overfit.py); the paper's 2.5e-4 barely moves it
         log)
    sub = out / "submission"
    _run("predict with test-time augmentation, write a challenge submission and draw it",
         "occupancy_flow_submission.binproto files as the challenge server takes them; pictures: truth | "
         "prediction | overlay per waypoint, a GIF, a filmstrip",
         [str(BIN / "hope-predict"), "--checkpoint", str(run_dir / "last.pt"), "--shards", str(chal), "--out", str(sub),
          "--tta", "--render", str(pics / "predictions"), "--render-limit", str(preset["render"])], log)
    metrics_json = out / "metrics.json"
    _run("score the submission", "the official metrics (mean over scenarios), as the challenge computes them",
         [occ, "evaluate", "--shards", str(chal), "--predictions", str(sub), "--json"], log, capture=metrics_json)
    scores = json.loads(metrics_json.read_text())
    print(f"   scored {scores['num_scenarios']} scenarios; means:")
    for k in METRIC_NAMES:
        print(f"   {k:40s} {scores[k]:.4f}")
    first = next(iter(scores["per_scenario"]))
    _run("draw the submission over the paper-preset sample's road and history",
         "any model's submission, drawn by occflow-data: prediction filled, truth outlined, at all 8 waypoints",
         [occ, "inspect", str(paper), "--scenario-id", first, "--predictions", str(sub), "--view", "filmstrip",
          "--render", str(pics / "filmstrip.png")], log)
    outputs = [
        ("synthetic WOMD files", raw),
        ("paper-preset zarr shards", paper),
        ("challenge-preset webdataset shards", chal),
        ("training run (metrics.jsonl, last.pt)", run_dir),
        ("challenge submission", sub),
        ("metrics", metrics_json),
        ("pictures", pics),
    ]
    if args.full:
        own = out / "submission_small_convnet"
        _run("bring your own model: examples/train_small_model.py",
             "a plain-PyTorch conv net on the same shards, its submission written and scored by occflow",
             [sys.executable, str(ROOT / "examples" / "train_small_model.py"), str(chal), str(own), "60"], log)
        outputs.append(("your own model's submission", own))

    print(f"\nDemo finished in {time.perf_counter() - t_start:.0f} s ({_children_cpu():.0f} s CPU, load "
          f"{os.getloadavg()[0]:.1f}). Outputs under {out.resolve()}:")
    for label, p in outputs + [("full log", log)]:
        print(f"  {label:40s} {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
