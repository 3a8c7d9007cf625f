"""hope-train and hope-predict on an Argoverse 2 dataset: the model takes its 6 waypoints from the dataset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from hope_model import create_model
from hope_model.checkpoint import load_checkpoint, save_checkpoint
from hope_model.cli import predict_main, train_main
from hope_model.model.registry import model_config
from occflow_data.cli.main import cli as occflow_cli
from occflow_data.metrics.submission import read_submission


@pytest.fixture(scope="module")
def av2_shards(av2_synth, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("av2train") / "ds"
    res = CliRunner().invoke(occflow_cli, ["-q", "rasterize", *map(str, av2_synth["train"][:2]), "--out", str(out),
                                           "--grid", "av2"])
    assert res.exit_code == 0, res.output
    return out


def test_config_takes_the_waypoints_from_the_grid():
    assert model_config("swin", "tiny", "av2").num_waypoints == 6
    assert model_config("swin", "tiny", "challenge").num_waypoints == 8
    assert model_config("swin", "tiny", "challenge").replace(grid="av2-paper").num_waypoints == 6
    with pytest.raises(ValueError, match=r"num_waypoints=8, but grid preset 'av2' \(Argoverse 2 motion "
                                         r"forecasting\) has 6 waypoints"):
        model_config("swin", "tiny", "av2", num_waypoints=8)


def test_train_and_predict_two_steps(av2_shards: Path, tmp_path: Path):
    run = tmp_path / "run"
    res = CliRunner().invoke(train_main, ["--shards", str(av2_shards), "--variant", "swin", "--preset", "tiny",
                                          "--max-steps", "2", "--out", str(run), "--device", "cpu", "--quiet"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    ck = load_checkpoint(run / "last.pt")
    assert ck["model_args"]["grid"] == "av2" and ck["model_args"]["num_waypoints"] == 6
    losses = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in losses if "loss" in r][-1] == 2
    out = tmp_path / "sub"
    res = CliRunner().invoke(predict_main, ["--checkpoint", str(run / "last.pt"), "--shards", str(av2_shards),
                                            "--out", str(out), "--device", "cpu", "--quiet"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    sub = read_submission(out, num_waypoints=6)
    assert len(sub) == 2 and all(sub[sid]["flow"].shape == (6, 256, 256, 2) for sid in sub)


def test_a_womd_checkpoint_is_refused_on_av2_shards(av2_shards: Path, tmp_path: Path):
    args = dict(variant="swin", preset="tiny", grid="challenge")
    ckpt = save_checkpoint(tmp_path / "womd.pt", {"model": create_model(**args).state_dict(), "model_args": args})
    res = CliRunner().invoke(predict_main, ["--checkpoint", str(ckpt), "--shards", str(av2_shards), "--out",
                                            str(tmp_path / "sub"), "--device", "cpu", "--quiet"])
    assert res.exit_code == 1 and "grid preset 'challenge', the dataset is at 'av2'" in res.output
