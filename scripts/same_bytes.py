"""Fingerprint what the data toolkit writes, to show a refactor changes no byte and no metric.

Rasterizes fixed inputs (the real WOMD records under ../shared/data/womd when present, and `occflow-data synth`
output) at both grid presets into zarr and webdataset, through the installed CLI, and records the SHA-256 of every
file written (shard members included) and the metrics of a fixed `occflow-data evaluate` run. Run it before and
after a change with the same --work directory (paths end up in the outputs) and compare the two JSON files:

    python scripts/same_bytes.py --work /tmp/same_bytes --out before.json
    python scripts/same_bytes.py --work /tmp/same_bytes --out after.json --compare before.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
WOMD = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "womd"


def _cli(*args: str) -> str:
    proc = subprocess.run([str(BIN / "occflow-data"), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"occflow-data {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return proc.stdout


def _hashes(root: Path) -> dict[str, str]:
    """SHA-256 of every file under `root` (zarr shards are directories: each member file counts)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".rasterize.lock"}


def _write_predictions(dataset: Path, out: Path) -> None:
    """Imperfect predictions from the dataset's truth (fixed noise), as challenge submission files."""
    from occflow_data.metrics.evaluate import GT_COLUMNS
    from occflow_data.metrics.submission import ScenarioPredictionArrays, SubmissionInfo, write_submission_files
    from occflow_data.dataset import open_dataset

    rng = np.random.default_rng(7)
    preds = []
    for s in open_dataset(dataset, columns=list(GT_COLUMNS)):
        obs = np.clip(s["gt_vehicles_observed_occupancy"] * 0.8 + rng.random((8, 256, 256)) * 0.2, 0, 1)
        occ = np.clip(s["gt_vehicles_occluded_occupancy"] * 0.6 + rng.random((8, 256, 256)) * 0.1, 0, 1)
        flow = s["gt_vehicles_flow"] + rng.uniform(-3, 3, (8, 256, 256, 2))
        preds.append(ScenarioPredictionArrays(s["scenario_id"], obs, occ, flow))
    info = SubmissionInfo("me@example.com", "same-bytes", ("A",), "a", "d", "https://example.com", False, False,
                          False, "1M")
    write_submission_files(out, preds, info, num_shards=1)


def run(work: Path) -> dict:
    """Rasterize every input x grid x format under `work` (emptied first); the hashes and the metrics."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    inputs = {}
    for name in ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord"):
        if (WOMD / name).is_file():
            inputs[name] = WOMD.resolve() / name
    synth = work / "synth.tfrecord"
    _cli("synth", "--out", str(synth), "--scenarios", "6", "--seed", "3")
    os.utime(synth, ns=(1_700_000_000_000_000_000,) * 2)  # the task records hold the input's mtime
    inputs["synth"] = synth
    result: dict = {"inputs": sorted(inputs), "datasets": {}}
    for label, path in inputs.items():
        for grid in ("paper", "challenge"):
            for fmt in ("zarr", "webdataset"):
                out = work / f"{label}-{grid}-{fmt}"
                _cli("-q", "rasterize", str(path), "--out", str(out), "--grid", grid, "--format", fmt)
                result["datasets"][out.name] = _hashes(out)
    _write_predictions(work / "synth-challenge-zarr", work / "sub")
    result["evaluate"] = json.loads(_cli("-q", "evaluate", "--shards", str(work / "synth-challenge-zarr"),
                                         "--predictions", str(work / "sub"), "--json", "--workers", "1"))
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="scratch directory (emptied)")
    ap.add_argument("--out", type=Path, required=True, help="JSON file of hashes and metrics to write")
    ap.add_argument("--compare", type=Path, help="an earlier --out file: exit 1 if anything differs")
    args = ap.parse_args()
    result = run(args.work)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    files = sum(len(v) for v in result["datasets"].values())
    print(f"{len(result['datasets'])} datasets, {files} files hashed; evaluate: {result['evaluate']['num_scenarios']} "
          f"scenarios -> {args.out}")
    if args.compare is None:
        return 0
    before = json.loads(args.compare.read_text())
    diffs = []
    for ds in sorted(set(before["datasets"]) | set(result["datasets"])):
        a, b = before["datasets"].get(ds, {}), result["datasets"].get(ds, {})
        diffs += [f"{ds}/{f}" for f in sorted(set(a) | set(b)) if a.get(f) != b.get(f)]
    if before["evaluate"] != result["evaluate"]:
        diffs.append("evaluate metrics")
    print("identical" if not diffs else f"{len(diffs)} differences: {diffs[:20]}")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
