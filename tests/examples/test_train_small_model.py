"""examples/train_small_model.py: a plain-PyTorch model trains on the shards, writes a submission and scores it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.metrics import METRIC_NAMES, read_submission

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "train_small_model.py"


def _dataset(synth_tfrecord: Path, out: Path, grid: str) -> Path:
    res = CliRunner().invoke(cli, ["-q", "rasterize", str(synth_tfrecord), "--out", str(out), "--grid", grid],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return out


def _run(ds: Path, out: Path, steps: int) -> dict[str, float]:
    proc = subprocess.run([sys.executable, str(SCRIPT), str(ds), str(out), str(steps)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = dict(re.findall(r"^(vehicles_\w+)\s+([0-9.]+)$", proc.stdout, re.M))
    assert sorted(table) == sorted(METRIC_NAMES), proc.stdout
    assert "scored scenarios: 4" in proc.stdout
    return {k: float(v) for k, v in table.items()}


def test_trains_writes_a_submission_and_scores_it(synth_tfrecord: Path, tmp_path: Path):
    ds = _dataset(synth_tfrecord, tmp_path / "ds", "challenge")
    untrained = _run(ds, tmp_path / "sub0", 0)
    trained = _run(ds, tmp_path / "sub", 30)
    sub = read_submission(tmp_path / "sub")
    assert len(sub) == 4 and sub.info.unique_method_name == "small-convnet"
    # 30 steps of plain PyTorch learn something: the observed-occupancy AUC rises well above the untrained net's
    assert trained["vehicles_observed_auc"] > untrained["vehicles_observed_auc"] + 0.05, (untrained, trained)
    assert json.dumps(trained)


@pytest.mark.parametrize("grid", ["paper"])
def test_paper_preset_input_is_cropped_and_pooled_to_the_output_grid(synth_tfrecord: Path, tmp_path: Path, grid):
    ds = _dataset(synth_tfrecord, tmp_path / "ds", grid)
    scores = _run(ds, tmp_path / "sub", 1)
    assert all(0.0 <= scores[n] for n in METRIC_NAMES)
