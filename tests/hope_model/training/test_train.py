"""hope-train on real shards: logs and checkpoints, kill-and-resume reproduces the uninterrupted run, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from hope_model.checkpoint import load_checkpoint
from hope_model.cli import resolve_train_config, train_main
from hope_model.training.distributed import weights_sha256
from hope_model.training.train import train
from hope_model.training.train_config import TrainConfig, config_from_dict
from occflow_data.errors import SchemaMismatchError
from occflow_data.dataset import read_dataset_metadata, write_dataset_metadata
from occflow_testing import train_data


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict[str, Path]:
    """3 training scenes as zarr (shards of 2 and 1) and 2 validation scenes as webdataset."""
    root = tmp_path_factory.mktemp("train")
    h = train_data
    return {
        "train": h.write_dataset(root / "train", h.rasterized_samples(3, seed=21), "zarr", per_shard=2),
        "val": h.write_dataset(root / "val", h.rasterized_samples(2, seed=22), "webdataset", per_shard=2),
    }


def _cfg(ds, out: Path, **kw) -> TrainConfig:
    d = {"out": str(out), "max_steps": 4, "seed": 3, "log_every": 1, "ckpt_every": 2, "deterministic": True,
         "progress": False, "data": {"shards": str(ds["train"]), "batch_size": 1, "record_samples": True},
         "model": {"variant": "swin", "preset": "tiny"}}
    for k, v in kw.items():
        if isinstance(v, dict):
            d.setdefault(k, {}).update(v)
        else:
            d[k] = v
    return config_from_dict(d)


def _lines(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]


def test_killed_run_resumes_to_the_same_weights(data, tmp_path):
    full = train(_cfg(data, tmp_path / "full"))
    assert full.step == 4
    # "kill" after 3 steps: last.pt is from step 2 (ckpt_every 2), step 3 is lost and must be redone
    part = train(_cfg(data, tmp_path / "part"), halt_after=3)
    assert part.step == 3 and load_checkpoint(tmp_path / "part" / "last.pt")["step"] == 2
    resumed = train(_cfg(data, tmp_path / "part", resume=True))
    assert resumed.step == 4
    assert resumed.weights_sha256 == full.weights_sha256
    a, b = load_checkpoint(tmp_path / "full" / "last.pt"), load_checkpoint(tmp_path / "part" / "last.pt")
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    assert all(torch.equal(x, y) for x, y in zip(a["rng"][0]["torch"], b["rng"][0]["torch"]))

    # the same data order (epoch 0 = the 3 scenes once, epoch 1 reshuffled) and the same losses and rates
    def order(run):
        return {
            r["step"]: r["scenario_id"] for r in map(json.loads, (run / "samples-rank0.jsonl").read_text().splitlines())
        }

    seen = order(tmp_path / "full")
    assert order(tmp_path / "part") == seen
    assert len({seen[s][0] for s in range(3)}) == 3
    loss = lambda run: {r["step"]: (r["loss"], r["lr"]) for r in _lines(run) if "loss" in r}  # noqa: E731
    assert loss(tmp_path / "full") == loss(tmp_path / "part")
    lines = _lines(tmp_path / "full")
    assert [r["step"] for r in lines if "loss" in r] == [1, 2, 3, 4]
    assert {"occupancy", "flow", "traced", "kl", "lr"} <= set(lines[0])
    assert lines[0]["lr"] == 2.5e-4 and lines[2]["lr"] == pytest.approx(2.5e-4 * 0.5)  # cosine over 4 steps
    assert lines[-1]["event"] == "done"
    ck = load_checkpoint(tmp_path / "full" / "last.pt")
    assert ck["model_args"] == {"variant": "swin", "preset": "tiny", "grid": "challenge", "num_waypoints": 8}
    assert ck["data"] == {"epoch": 1, "batch_in_epoch": 1, "seed": 3, "batch_size": 1, "world_size": 1}
    assert ck["config"]["optim"]["lr"] == 2.5e-4 and ck["config"]["optim"]["weight_decay"] == 0.01
    assert set(ck["optimizer"]) == {"state", "param_groups"} and ck["step"] == 4
    again = resolve_train_config(str(tmp_path / "full" / "config.json"), {"resume": True})
    assert again == _cfg(data, tmp_path / "full", resume=True)  # RUN/config.json feeds back as --config


def test_resume_refuses_another_batch_size(data, tmp_path):
    from hope_model.checkpoint import save_checkpoint

    save_checkpoint(
        tmp_path / "r" / "last.pt",
        {
            "model": {},
            "model_args": {"variant": "swin", "preset": "tiny", "grid": "challenge", "num_waypoints": 8},
            "step": 1,
            "data": {"seed": 3, "batch_size": 1, "world_size": 1},
        },
    )
    with pytest.raises(ValueError, match="batch_size=1, this run has batch_size=2"):
        train(_cfg(data, tmp_path / "r", resume=True, data={"batch_size": 2}))


def test_shards_of_another_schema_or_grid_are_refused(data, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(data["val"], bad)
    meta = read_dataset_metadata(bad)
    write_dataset_metadata(bad, {**meta, "schema_version": 999})
    with pytest.raises(SchemaMismatchError, match="schema version 999"):
        train(_cfg(data, tmp_path / "o", data={"val_shards": str(bad)}))
    meta["grid"] = {**meta["grid"], "name": "paper"}
    write_dataset_metadata(bad, meta)
    with pytest.raises(SchemaMismatchError, match="grid preset 'paper' but the model is at 'challenge'"):
        train(_cfg(data, tmp_path / "o", data={"val_shards": str(bad)}))


def test_cli_config_file_flags_override_and_help(data, tmp_path):
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps({"max_steps": 50, "optim": {"lr": 1e-3}, "data": {"shards": str(data["train"])}}))
    cfg = resolve_train_config(str(conf), {"out": str(tmp_path / "o"), "lr": 5e-4, "batch_size": None},
                               ("latent=false",))
    assert cfg.max_steps == 50 and cfg.optim.lr == 5e-4 and cfg.optim.weight_decay == 0.01
    assert cfg.model.overrides == {"latent": False}
    with pytest.raises(ValueError, match="unknown config keys \\['lr'\\]"):
        config_from_dict({"lr": 1})
    with pytest.raises(ValueError, match="sets 'variant', which is no HopeConfig field: choose the factory"):
        resolve_train_config(str(conf), {"out": "o"}, ('variant="3d"',))
    res = CliRunner().invoke(train_main, ["--help"])
    assert res.exit_code == 0 and "Examples:" in res.output and "torchrun" in res.output
    res = CliRunner().invoke(train_main, ["--shards", str(data["train"])])
    assert res.exit_code != 0 and "missing --out" in res.output


def test_weights_hash_sees_every_change():
    m = torch.nn.Linear(2, 2)
    h = weights_sha256(m)
    with torch.no_grad():
        m.bias[0] += 1e-6
    assert weights_sha256(m) != h


def test_epochs_over_several_directories_log_interval_means(data, tmp_path):
    """--epochs 1 over two directories (3 zarr + 2 webdataset scenes) = 5 steps of batch 1; a line every 2 steps
    carries the mean of those steps (the same run logged every step gives the values), throughput and memory."""
    both = {"shards": [str(data["train"]), str(data["val"])]}
    every = train(_cfg(data, tmp_path / "every", max_steps=None, epochs=1, data=both))
    pairs = train(_cfg(data, tmp_path / "pairs", max_steps=None, epochs=1, log_every=2, data=both))
    assert every.step == pairs.step == 5 and every.weights_sha256 == pairs.weights_sha256
    a = {r["step"]: r for r in _lines(tmp_path / "every") if "loss" in r}
    b = {r["step"]: r for r in _lines(tmp_path / "pairs") if "loss" in r}
    assert sorted(a) == [1, 2, 3, 4, 5] and sorted(b) == [2, 4, 5]
    for key in ("loss", "occupancy", "flow", "traced", "kl", "observed_occupancy"):
        assert b[2][key] == pytest.approx((a[1][key] + a[2][key]) / 2, rel=1e-9), key
        assert b[4][key] == pytest.approx((a[3][key] + a[4][key]) / 2, rel=1e-9), key
        assert b[5][key] == pytest.approx(a[5][key], rel=1e-12), key
    assert a[1]["loss"] != a[2]["loss"]  # so the mean is not one step's value
    assert [b[s]["steps_in_interval"] for s in (2, 4, 5)] == [2, 2, 1]
    for r in b.values():
        assert r["samples_per_s"] == pytest.approx(r["steps_per_s"]) and r["steps_per_s"] > 0
        assert r["memory_measure"] == "cpu_peak_rss" and r["peak_memory_mb"] > 100
    from occflow_data.dataset import read_manifest

    seen = {s for x in (tmp_path / "every" / "samples-rank0.jsonl").read_text().splitlines()
            for s in json.loads(x)["scenario_id"]}
    ids = read_manifest(data["train"]).column("scenario_id").to_pylist() + read_manifest(data["val"]).column(
        "scenario_id").to_pylist()
    assert seen == set(ids)


def test_resume_and_predict_never_read_the_pretrained_file(data, tmp_path):
    """The checkpoint holds the weights: a pretrained file named in model_args (gone since) is not needed."""
    from hope_model.checkpoint import save_checkpoint
    from hope_model.inference.predict import load_model

    run = tmp_path / "r"
    train(_cfg(data, run, max_steps=2, ckpt_every=1), halt_after=1)
    ck = load_checkpoint(run / "last.pt")
    ck["model_args"]["swin_pretrained_file"] = str(tmp_path / "gone.safetensors")
    save_checkpoint(run / "last.pt", ck)
    assert train(_cfg(data, run, max_steps=2, ckpt_every=1, resume=True)).step == 2
    ck = load_checkpoint(run / "last.pt")
    assert ck["model_args"] == {"variant": "swin", "preset": "tiny", "grid": "challenge", "num_waypoints": 8}
    ck["model_args"]["swin_pretrained_file"] = str(tmp_path / "gone.safetensors")
    save_checkpoint(run / "last.pt", ck)
    loaded = load_model(run / "last.pt")  # hope-predict's loader
    assert loaded.model_args == {"variant": "swin", "preset": "tiny", "grid": "challenge", "num_waypoints": 8}
    assert all(torch.equal(v, ck["model"][k]) for k, v in loaded.model.state_dict().items())


def test_without_enriched_inputs_the_loaders_read_only_occupancy_and_road_all():
    from hope_model.model.config import HopeConfig
    from hope_model.model.hope import basic_input_mask
    from hope_model.model.inputs import model_channels

    assert model_channels(HopeConfig()) is None  # all 98 channels
    basic = model_channels(HopeConfig(enriched_inputs=False))
    assert basic == torch.nonzero(basic_input_mask()).flatten().tolist() == list(range(22)) + [69]
