"""make demo's script end to end, at its smallest: every step runs the real CLI and leaves what the README lists."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from PIL import Image

from scripts.demo import FULL, QUICK, build_parser


def test_quick_and_full_settings():
    assert QUICK["steps"] < FULL["steps"] and QUICK["scenarios"] < FULL["scenarios"]
    args = build_parser().parse_args(["--full", "--steps", "7"])
    assert args.full and args.steps == 7 and args.scenarios is None


def test_demo_runs_end_to_end(tmp_path: Path):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "scripts/demo.py", "--out", str(out), "--scenarios", "2",
                           "--steps", "1", "--workers", "1"], capture_output=True, text=True, timeout=900,
                          cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Demo finished" in proc.stdout and proc.stdout.count("\n== ") == 11
    scores = json.loads((out / "metrics.json").read_text())
    assert scores["num_scenarios"] == 2 and 0.0 <= scores["vehicles_observed_auc"] <= 1.0
    pics = out / "pictures"
    assert Image.open(pics / "sample_paper.png").width > 1000
    assert Image.open(pics / "filmstrip.png").width >= 4 * 256
    assert len(list((pics / "predictions").glob("*.gif"))) == 1
    assert (out / "run_tiny_swin" / "last.pt").is_file()
