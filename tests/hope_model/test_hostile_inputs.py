"""hope-train and hope-predict against hostile inputs (issue 27): a user's files beside the outputs, empty id lists,
config values of the wrong type or range, malicious pickles as weights, another run's directory. Real commands on
real files: each bad input is one error line, its exit code, and nothing changed."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from hope_model import create_model
from hope_model.checkpoint import save_checkpoint
from hope_model.cli import predict_main, train_main
from occflow_testing import train_data


class _RunsCode:
    """Unpickling this would run `touch <marker>`: no loader of the project may do it."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile_model")
    h = train_data
    shards = h.write_dataset(root / "ds", h.rasterized_samples(2, seed=3), "webdataset", per_shard=2)
    torch.manual_seed(0)
    args = dict(variant="swin", preset="tiny", grid="challenge")
    ckpt = save_checkpoint(root / "tiny.pt", {"model": create_model(**args).state_dict(), "model_args": args})
    marker = root / "PWNED"
    evil = root / "evil.pt"
    torch.save({"model": {}, "model_args": args, "x": _RunsCode(marker)}, evil)
    (root / "evil.pkl").write_bytes(pickle.dumps(_RunsCode(marker)))
    return root, shards, ckpt, marker


def _one_error(res, code: int, fragment: str) -> str:
    assert res.exit_code == code, res.output
    errors = [line for line in res.output.splitlines() if line.startswith("Error: ")]
    assert len(errors) == 1 and fragment in errors[0], res.output
    assert "Traceback" not in res.output
    return errors[0]


def _predict(*args: str):
    return CliRunner().invoke(predict_main, ["--device", "cpu", "--quiet", *args])


def test_predict_removes_only_the_names_it_writes(setup):
    root, shards, ckpt, _ = setup
    out = root / "sub"
    out.mkdir()
    earlier = out / "occupancy_flow_submission.binproto-00000-of-00007"  # an earlier run's, other count
    earlier.write_bytes(b"an earlier run")
    killed = out / ".occupancy_flow_submission.binproto-00003-of-00007.tmp-999999999-0123abcd"  # its pid is gone
    killed.write_bytes(b"half")
    mine = {n: f"mine {n}".encode() for n in ("occupancy_flow_submission.binproto-00000-of-00001.bak",
                                               "occupancy_flow_submission.binproto-notes.txt",
                                               "occupancy_flow_submission.binproto-00000-of-00001~",
                                               "my-occupancy_flow_submission.binproto-00000-of-00001")}
    for name, data in mine.items():
        (out / name).write_bytes(data)
    (out / "occupancy_flow_submission.binproto-00001-of-00007").mkdir()  # a directory: never removed
    res = _predict("--checkpoint", str(ckpt), "--shards", str(shards), "--out", str(out), "--num-shards", "1")
    assert res.exit_code == 0, res.output
    assert not earlier.exists() and not killed.exists()
    assert {n: (out / n).read_bytes() for n in mine} == mine
    assert (out / "occupancy_flow_submission.binproto-00001-of-00007").is_dir()
    lines = res.output.strip().splitlines()  # said even with -q: the summary is the result
    assert "replaced 1 submission file(s) of an earlier run: occupancy_flow_submission.binproto-00000-of-00007" in \
        lines
    assert any(line.startswith("left alone 5 file(s) not written by hope-predict: ") for line in lines), lines
    # ... and a directory of predictions is read as the tool's files only (evaluate --predictions DIR): none of those
    from occflow_data.metrics.submission import read_submission
    from occflow_data.dataset import read_manifest

    assert sorted(read_submission(out)) == sorted(read_manifest(shards).column("scenario_id").to_pylist())


@pytest.mark.parametrize("content", ["", "\n  \n\t\n"], ids=["empty", "blank"])
def test_an_empty_id_list_is_refused(setup, content):
    root, shards, ckpt, _ = setup
    ids = root / "ids.txt"
    ids.write_text(content)
    out = root / f"sub_{len(content)}"
    res = _predict("--checkpoint", str(ckpt), "--shards", str(shards), "--out", str(out), "--scenario-ids", str(ids),
                   "--account-name", "me@example.com", "--authors", "A", "--affiliation", "L", "--method-link", "u")
    _one_error(res, 1, f"{ids}: lists no scenario id")
    assert not out.exists()  # refused before anything was written


def test_malicious_pickles_are_refused_with_exit_1_and_never_run(setup):
    root, shards, ckpt, marker = setup
    for evil in (root / "evil.pt", root / "evil.pkl"):
        run = root / f"run_{evil.suffix[1:]}"
        res = CliRunner().invoke(train_main, ["--shards", str(shards), "--out", str(run), "--device", "cpu",
                                              "--max-steps", "1", "--pretrained", str(evil), "-q"])
        _one_error(res, 1, f"--pretrained {evil}: holds pickled objects that are not tensors")
        assert not run.exists()
        res = _predict("--checkpoint", str(evil), "--shards", str(shards), "--out", str(root / "p_evil"))
        _one_error(res, 1, f"{evil}: not a readable checkpoint")
        resumed = root / f"resume_{evil.suffix[1:]}"
        resumed.mkdir()
        (resumed / "last.pt").write_bytes(evil.read_bytes())
        res = CliRunner().invoke(train_main, ["--shards", str(shards), "--out", str(resumed), "--device", "cpu",
                                              "--max-steps", "1", "--resume", "-q"])
        _one_error(res, 1, "last.pt: not a readable checkpoint")
    assert not marker.exists()


def test_pretrained_weights_of_another_shape_are_refused_before_any_work(setup):
    from safetensors.torch import save_file

    root, shards, _, _ = setup
    wrong = root / "wrong.safetensors"
    save_file({"patch_embed.proj.weight": torch.zeros(5, 3, 4, 4)}, str(wrong))
    damaged = root / "damaged.safetensors"
    damaged.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{not json")
    for path, fragment in ((wrong, f"{wrong}: not a checkpoint of this swin encoder"),
                           (damaged, f"--pretrained {damaged}: not a readable safetensors file")):
        run = root / f"run_{path.stem}"
        res = CliRunner().invoke(train_main, ["--shards", str(shards), "--out", str(run), "--device", "cpu",
                                              "--max-steps", "1", "--pretrained", str(path), "-q"])
        _one_error(res, 1, fragment)
        assert not run.exists()


BAD_VALUES = [
    ({"optim": {"lr": float("inf")}}, "config optim.lr: Infinity is not a finite number"),
    ({"optim": {"lr": -1e-3}}, "config optim.lr: -0.001 is outside 0 < x"),
    ({"data": {"batch_size": "2"}}, 'config data.batch_size: "2" is not an integer'),
    ({"data": {"batch_size": 0}}, "config data.batch_size: 0 is outside 1 <= x <= 65536"),
    ({"data": {"num_workers": -1}}, "config data.num_workers: -1 is outside 0 <= x <= 256"),
    ({"log_every": 0}, "config log_every: 0 is outside 1 <= x"),
    ({"ckpt_every": -5}, "config ckpt_every: -5 is outside 1 <= x"),
    ({"eval_every": 1.5}, "config eval_every: 1.5 is not an integer"),
    ({"amp": "yes"}, 'config amp: "yes" is not true or false'),
    ({"swa": {"snapshots_per_epoch": 0}}, "config swa.snapshots_per_epoch: 0 is outside 1 <= x"),
    ({"model": {"overrides": {"fpn_channels": 100000}}},
     "config model.overrides: model option fpn_channels: 100000 is outside 1 <= x <= 4096"),
    ({"model": {"overrides": {"swin_depths": [1, "2", 1, 1]}}}, 'swin_depths: [1, "2", 1, 1] holds "2", which is not'),
    ({"model": {"overrides": {"latent": 1}}}, "model option latent: 1 is not true or false"),
    ({"model": {"overrides": {"occ_weight": float("nan")}}}, "model option occ_weight: NaN is not a finite number"),
    ({"model": {"overrides": {"regnet": "resnet50"}}}, "model option regnet: 'resnet50' is not a timm regnet* model"),
    ({"model": {"overrides": {"swin_num_heads": [3, 3, 3, 3]}}}, "do not make a working model: its forward pass"),
    ({"model": {"overrides": {"swin_patch_size": 3}}}, "encoders disagree on feature strides"),
    ({"model": {"variant": "vit"}}, "config model.variant: 'vit' is not one of"),
    ({"data": 7}, "config data: int is not an object"),
    ({"device": "gpu"}, "config device: 'gpu' is not auto, cpu, cuda or cuda:N"),
]


@pytest.mark.parametrize("values, fragment", BAD_VALUES, ids=[str(v) for v, _ in BAD_VALUES])
def test_every_config_value_is_checked_before_any_work(setup, values, fragment):
    root, shards, _, _ = setup
    config = root / "bad.json"
    config.write_text(json.dumps(values))  # Infinity and NaN as Python's json writes them
    run = root / "run_bad"
    res = CliRunner().invoke(train_main, ["--config", str(config), "--shards", str(shards), "--out", str(run),
                                          "--max-steps", "1", "-q"])
    _one_error(res, 1, fragment)
    assert not run.exists()  # nothing started


def test_flags_and_model_options_are_checked_the_same_way(setup):
    root, shards, _, _ = setup
    run = root / "run_flags"
    base = ["--shards", str(shards), "--out", str(run), "--max-steps", "1", "-q"]
    _one_error(CliRunner().invoke(train_main, [*base, "--lr", "inf"]), 1, "config optim.lr: Infinity")
    _one_error(CliRunner().invoke(train_main, [*base, "--batch-size", "0"]), 1, "config data.batch_size: 0")
    _one_error(CliRunner().invoke(train_main, [*base, "--model-option", "decoder_channels=1e9"]), 1,
               "model option decoder_channels: 1000000000.0 is not an integer")
    _one_error(CliRunner().invoke(train_main, [*base, "--model-option", "lstm_channels=\"8\""]), 1,
               'model option lstm_channels: "8" is not an integer')
    assert not run.exists()


def test_deep_or_huge_config_files_are_one_line(setup):
    root, shards, _, _ = setup
    deep = root / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    _one_error(CliRunner().invoke(train_main, ["--config", str(deep)]), 2, "not valid JSON: nested too deeply")
    huge = root / "huge.json"
    huge.write_text(json.dumps({"description": "x" * (2 << 20)}))
    _one_error(CliRunner().invoke(train_main, ["--config", str(huge)]), 2, "more than a config file holds")


def test_a_new_run_never_overwrites_another_runs_files(setup):
    root, shards, _, _ = setup
    run = root / "earlier_run"
    run.mkdir()
    (run / "config.json").write_text("{}")  # e.g. the config a user keeps in the run directory
    (run / "last.pt").write_bytes(b"weights of a week of training")
    res = CliRunner().invoke(train_main, ["--shards", str(shards), "--out", str(run), "--max-steps", "1", "-q"])
    _one_error(res, 1, f"--out {run} already holds a training run (config.json, last.pt): --resume continues it")
    assert (run / "last.pt").read_bytes() == b"weights of a week of training"
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "last.pt"]
