"""`make demo`: the whole product end to end on the embedded synthetic default, no download.

Synthetic WOMD scenes -> paper- and challenge-preset shards -> validation -> pictures -> a tiny HOPE trained for a
few hundred steps -> a challenge submission -> its metrics. Every step runs the real command-line tool, as a person
would, and the demo prints where each output is.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

from occflow_data.metrics import METRIC_NAMES

BIN = Path(sys.executable).parent


def _run(step: str, argv: list[str], log: Path) -> None:
    """Run one CLI step, teeing its output to a log; stop the demo with the log's tail if it fails."""
    print(f"\n== {step}\n$ {shlex.join(argv)}", flush=True)
    t0 = time.perf_counter()
    with log.open("a") as f:
        f.write(f"\n== {step}\n$ {shlex.join(argv)}\n")
        f.flush()
        proc = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        f.write(proc.stdout)
    out = proc.stdout.strip().splitlines()
    for line in out[-15:]:
        print(f"   {line}")
    if proc.returncode != 0:
        raise SystemExit(f"demo step '{step}' failed (exit {proc.returncode}); full log: {log}")
    print(f"   ({time.perf_counter() - t0:.1f} s)", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the demo into --out."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("demo_out"))
    ap.add_argument("--scenarios", type=int, default=24, help="synthetic scenes in all (split over 3 files)")
    ap.add_argument("--steps", type=int, default=200, help="training steps of the tiny HOPE")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    log = out / "demo.log"
    log.write_text("")
    occ = str(BIN / "occflow-data")
    t_start = time.perf_counter()

    raw = out / "womd"
    raw.mkdir(exist_ok=True)
    n_files = 3
    per_file = max(1, args.scenarios // n_files)
    for i in range(n_files):
        fmt = "tf_example" if i == n_files - 1 else "scenario"
        name = ("training_tfexample" if fmt == "tf_example" else "training") + f".tfrecord-{i:05d}-of-{n_files:05d}"
        _run(
            f"synthetic WOMD file {i + 1}/{n_files} ({fmt})",
            [occ, "synth", "--out", str(raw / name), "--scenarios", str(per_file), "--seed", str(i), "--format", fmt],
            log,
        )
    inputs = sorted(str(p) for p in raw.iterdir())

    paper = out / "shards_paper_zarr"
    chal = out / "shards_challenge_wds"
    _run(
        "rasterize, paper preset (768x768 input), zarr v3",
        [occ, "-q", "rasterize", *inputs, "--out", str(paper), "--format", "zarr", "--grid", "paper",
         "--workers", str(args.workers), "--samples-per-shard", "8"],
        log,
    )
    _run(
        "rasterize, challenge preset (256x256 input), webdataset",
        [occ, "-q", "rasterize", *inputs, "--out", str(chal), "--format", "webdataset", "--grid", "challenge",
         "--workers", str(args.workers), "--samples-per-shard", "8"],
        log,
    )
    _run("validate the paper-preset dataset", [occ, "validate", str(paper)], log)
    _run("validate the challenge-preset dataset", [occ, "validate", str(chal)], log)
    pics = out / "pictures"
    pics.mkdir(exist_ok=True)
    _run(
        "inspect and render one paper-preset sample",
        [occ, "inspect", "shard", str(paper), "--render", str(pics / "sample_paper.png")],
        log,
    )

    run_dir = out / "run_tiny_swin"
    _run(
        f"train a tiny HOPE-Swin for {args.steps} steps on the challenge-preset shards",
        [str(BIN / "hope-train"), "--shards", str(chal), "--val-shards", str(chal), "--variant", "swin",
         "--preset", "tiny", "--max-steps", str(args.steps), "--out", str(run_dir), "--eval-every", str(args.steps),
         "--lr", "3e-3"],  # the tiny model's rate (benchmarks/overfit.py); the paper's 2.5e-4 barely moves it in 200 steps
        log,
    )
    sub = out / "submission"
    _run(
        "predict with test-time augmentation and write a challenge submission",
        [str(BIN / "hope-predict"), "--checkpoint", str(run_dir / "last.pt"), "--shards", str(chal), "--out", str(sub),
         "--tta", "--render", str(pics / "predictions")],
        log,
    )
    metrics_json = out / "metrics.json"
    sub_files = sorted(str(p) for p in sub.glob("occupancy_flow_submission.binproto-*"))
    print(f"\n== score the submission\n$ occflow-data evaluate --shards {chal} --predictions ... --json", flush=True)
    proc = subprocess.run(
        [occ, "evaluate", "--shards", str(chal), "--predictions", *sub_files, "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"demo step 'evaluate' failed: {proc.stderr.strip()[-2000:]}")
    metrics_json.write_text(proc.stdout)
    scores = json.loads(proc.stdout)
    print(f"   scored {scores.get('num_scenarios', len(scores.get('per_scenario', {})))} scenarios; means:")
    for k in METRIC_NAMES:
        print(f"   {k:40s} {scores[k]:.4f}")

    print(f"\nDemo finished in {time.perf_counter() - t_start:.0f} s. Outputs under {out.resolve()}:")
    for label, p in [
        ("synthetic WOMD files", raw),
        ("paper-preset zarr shards", paper),
        ("challenge-preset webdataset shards", chal),
        ("training run (metrics.jsonl, last.pt)", run_dir),
        ("challenge submission", sub),
        ("metrics", metrics_json),
        ("pictures", pics),
        ("full log", log),
    ]:
        print(f"  {label:40s} {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
