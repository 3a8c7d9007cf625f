"""What a data-only install must do in any supported environment; run by scripts/compat.py inside each one.

Rasterizes the real WOMD records (or, without them, `occflow-data synth` scenes) through the installed CLI into a
zarr dataset (paper grid) and a webdataset one (challenge grid), validates both, reads a shard back with plain
zarr (a fresh interpreter that never imports occflow: the codec comes through zarr's entry point) and with plain
webdataset, scores the truth against itself, draws a picture, tries the model tools, and prints one JSON object: the
versions, a SHA-256 per written file and per decoded array, and what each step said.

    python scripts/compat_check.py --work DIR [--records DIR] [--no-picture]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from importlib import metadata
from pathlib import Path

BIN = Path(sys.executable).parent
PACKAGES = ("numpy", "zarr", "numcodecs", "pyarrow", "webdataset", "opencv-python-headless", "protobuf", "pillow",
            "google-crc32c", "click", "tqdm", "torch")
RECORDS = ("motion_data_one_scenario.tfrecord", "motion_data_one_example.tfrecord")
# Files whose bytes are not the data's: paths of this run, and parquet files, which name the pyarrow that wrote
# them (the manifest is compared by its rows instead; checksums.json by its other entries).
NOT_COMPARED = ("resolved_config.json", ".rasterize.lock")


STEP_SECONDS: dict[str, float] = {}


def _run(*args: str, label: str | None = None) -> subprocess.CompletedProcess:
    """Run a command; its wall seconds add up under `label` (default: the program and its first arguments)."""
    t0 = time.perf_counter()
    proc = subprocess.run(list(args), capture_output=True, text=True, timeout=300)
    name = label or " ".join(Path(a).name if "/" in a else a for a in args[:3])
    STEP_SECONDS[name] = STEP_SECONDS.get(name, 0.0) + round(time.perf_counter() - t0, 2)
    return proc


def _cli(*args: str) -> str:
    proc = _run(str(BIN / "occflow-data"), *args)
    if proc.returncode != 0:
        raise SystemExit(f"occflow-data {' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return proc.stdout


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_hashes(root: Path) -> dict[str, str]:
    """SHA-256 of every data file of a dataset (zarr shards are directories: each member counts)."""
    return {str(p.relative_to(root)): _sha(p.read_bytes()) for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in (*NOT_COMPARED, "checksums.json") and p.suffix != ".parquet"}


def _manifest_rows(root: Path) -> str:
    import pyarrow.parquet as pq

    return _sha(json.dumps(pq.read_table(root / "manifest.parquet").to_pylist(), sort_keys=True,
                           default=str).encode())


PLAIN_ZARR = """
    import hashlib, json, sys
    import zarr
    g = zarr.open_group(sys.argv[1], mode="r")
    out = {k: hashlib.sha256(g[k][0].tobytes()).hexdigest() for k in sorted(g.array_keys()) if k != "channel"}
    out["input_2d[0:1, 0:22]"] = hashlib.sha256(g["input_2d"][0:1, 0:22].tobytes()).hexdigest()
    out["codec_from_entry_point"] = "occflow_data.format.zarr_codec" in sys.modules
    out["zarr"] = zarr.__version__
    print(json.dumps(out))
"""

PLAIN_WDS = """
    import hashlib, json, sys
    import numpy as np, webdataset as wds
    from occflow_data.storage import occflow_decoder
    out = {}
    for s in wds.WebDataset(sys.argv[1:], shardshuffle=False).decode(occflow_decoder, pre=[], post=[]):
        for k, v in sorted(s.items()):
            if isinstance(v, np.ndarray):
                out[f"{s['__key__']}/{k}"] = hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()
    print(json.dumps(out))
"""


def _fresh(label: str, code: str, *args: str) -> dict:
    """Run `code` in a fresh interpreter of this environment; it prints one JSON object last."""
    proc = _run(sys.executable, "-c", textwrap.dedent(code), *args, label=label)
    if proc.returncode != 0:
        raise SystemExit(f"fresh interpreter failed: {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _self_score(dataset: Path) -> float:
    """The metrics of the truth against itself (cv2's warp and the AUC path): observed AUC of the first scene."""
    from occflow_data.metrics import compute_occupancy_flow_metrics
    from occflow_data.dataset import open_dataset

    s = open_dataset(dataset)[0]
    truth = {k: v[None] for k, v in s.items() if k.startswith("gt_vehicles_")}
    guess = {"observed_occupancy": truth["gt_vehicles_observed_occupancy"],
             "occluded_occupancy": truth["gt_vehicles_occluded_occupancy"], "flow": truth["gt_vehicles_flow"]}
    return float(compute_occupancy_flow_metrics(truth, guess)["vehicles_observed_auc"])


def _model_tools(dataset: Path, work: Path) -> dict:
    """What hope-train and hope-predict answer: without torch, a real command line (it must name the extra and
    exit 1 before anything runs); with torch, only --help (a real run is the main suite's business)."""
    has_torch = importlib.util.find_spec("torch") is not None
    args = {"hope-train": ["--shards", str(dataset), "--out", str(work / "run"), "--max-steps", "1"],
            "hope-predict": ["--checkpoint", str(work / "run" / "last.pt"), "--shards", str(dataset), "--out",
                             str(work / "sub")]}
    out = {}
    for tool, tool_args in args.items():
        proc = _run(str(BIN / tool), *(["--help"] if has_torch else tool_args))
        out[tool] = {"rc": proc.returncode, "stderr": proc.stderr.strip()[-500:], "help": "Usage:" in proc.stdout}
    return out


def _checksum_entries(root: Path) -> str:
    """checksums.json without the entries of files not compared (a run's paths, parquet files)."""
    doc = json.loads((root / "checksums.json").read_text())
    kept = [f for f in doc["files"] if Path(f[0]).name not in NOT_COMPARED and not f[0].endswith(".parquet")]
    return _sha(json.dumps(kept).encode())


def _versions() -> dict:
    out = {"python": ".".join(map(str, sys.version_info[:3]))}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="scratch directory (emptied)")
    ap.add_argument("--records", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
                    / "womd", help="directory of the real WOMD records (default ../shared/data/womd)")
    ap.add_argument("--no-picture", dest="picture", action="store_false",
                    help="skip `inspect --render` (where the main test suite draws pictures anyway)")
    args = ap.parse_args()
    work = args.work.resolve()
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    inputs = [str((args.records / n).resolve()) for n in RECORDS if (args.records / n).is_file()]
    if not inputs:  # a clone without the shared records: synthetic scenes, fixed seed
        inputs = [str(work / "synth.tfrecord")]
        _cli("-q", "synth", "--out", inputs[0], "--scenarios", "2", "--seed", "3")
        os.utime(inputs[0], ns=(1_700_000_000_000_000_000,) * 2)  # the task records hold the input's mtime
    result: dict = {"versions": _versions(), "inputs": [Path(p).name for p in inputs], "files": {}}
    for fmt, grid in (("zarr", "paper"), ("webdataset", "challenge")):
        out = work / fmt
        _cli("-q", "rasterize", *inputs, "--out", str(out), "--format", fmt, "--grid", grid)
        validated = json.loads(_cli("-q", "validate", str(out), "--json"))
        result[f"validate_{fmt}"] = {k: validated[k] for k in ("ok", "samples", "checked", "faults")}
        result["files"][fmt] = _file_hashes(out)
        result["files"][fmt]["checksums.json (compared entries)"] = _checksum_entries(out)
        result[f"manifest_{fmt}"] = _manifest_rows(out)
    zarr_shard = sorted((work / "zarr" / "shards").glob("*.zarr"))[0]
    result["plain_zarr"] = _fresh("plain zarr", PLAIN_ZARR, str(zarr_shard))
    tars = sorted((work / "webdataset" / "shards").glob("*.tar"))
    result["plain_webdataset"] = _fresh("plain webdataset", PLAIN_WDS, *map(str, tars))
    result["self_score_observed_auc"] = _self_score(work / "zarr")
    if args.picture:  # pillow and cv2's drawing; not compared (fonts and PNG bytes differ between pillow releases)
        _cli("-q", "inspect", str(work / "zarr"), "--render", str(work / "sample.png"))
        result["picture_bytes"] = (work / "sample.png").stat().st_size
    result["model_tools"] = _model_tools(work / "zarr", work)
    result["step_seconds"] = STEP_SECONDS
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
