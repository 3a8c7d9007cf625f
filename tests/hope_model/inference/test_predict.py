"""hope-predict end to end on real shards: ensemble, TTA, scenario filter, pictures; scored by occflow-data evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from hope_model import create_model
from hope_model.checkpoint import save_checkpoint
from hope_model.cli import predict_main
from hope_model.inference.ensemble import ensemble
from hope_model.inference.tta import predict as predict_one
from occflow_data.cli.main import cli as occflow_cli
from occflow_data.errors import SchemaMismatchError
from occflow_data.metrics.submission import read_submission
from occflow_data.dataset import open_dataset
from occflow_data.torch_adapters import collate_samples
from occflow_data.viz import style as viz_style
from occflow_testing import train_data


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    h = train_data
    shards = h.write_dataset(root / "ds", h.rasterized_samples(3, seed=11), "webdataset", per_shard=2)
    ckpts = []
    for i, variant in enumerate(("swin", "3d")):
        torch.manual_seed(i)
        args = dict(variant=variant, preset="tiny", grid="challenge")
        model = create_model(**args)
        ckpts.append(save_checkpoint(root / f"{variant}.pt", {"model": model.state_dict(), "model_args": args}))
    return root, shards, ckpts


def test_ensemble_tta_submission_is_scored_by_evaluate(setup):
    root, shards, ckpts = setup
    ds = open_dataset(shards)
    ids = [ds[i]["scenario_id"] for i in range(len(ds))]
    (root / "ids.txt").write_text(f"{ids[0]}\n{ids[2]}\n")
    out, pics = root / "sub", root / "pics"
    res = CliRunner().invoke(predict_main, [
        "--checkpoint", str(ckpts[0]), "--checkpoint", str(ckpts[1]), "--weights", "3,1", "--tta",
        "--shards", str(shards), "--out", str(out), "--scenario-ids", str(root / "ids.txt"),
        "--render", str(pics), "--render-limit", "1", "--device", "cpu", "--quiet",
        "--account-name", "me@example.com", "--authors", "A. Author", "--affiliation", "Lab",
        "--method-link", "https://example.com",
    ], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "upload archive:" in res.output and "2 scenarios in 2 files" in res.output
    files = sorted(p for p in out.iterdir() if p.name != "submission.tar.gz")
    assert [f.name for f in files] == ["occupancy_flow_submission.binproto-00000-of-00002",
                                       "occupancy_flow_submission.binproto-00001-of-00002"]
    sub = read_submission(files)
    assert sorted(sub) == sorted([ids[0], ids[2]])

    # The submitted arrays are the 0.75/0.25 ensemble of the two models, each with TTA, quantized.
    batch = collate_samples([ds[2]])
    preds = []
    for i, variant in enumerate(("swin", "3d")):
        torch.manual_seed(i)
        m = create_model(variant, "tiny", "challenge").eval()
        m.load_state_dict(torch.load(ckpts[i], weights_only=True)["model"])
        preds.append(predict_one(m, batch, tta=True, input_size=256))
    want = ensemble(preds, [0.75, 0.25])
    got = sub[ids[2]]
    occ = np.round(np.clip(want["observed_occupancy"][0].numpy(), 0, 1) * 255)
    assert np.abs(got["observed_occupancy"] * 255 - occ).max() <= 1.0 + 1e-3
    single = preds[0]["observed_occupancy"][0].numpy() * 255
    # the second model did count: the submission is the ensemble, measurably not model 0 alone
    assert (
        np.abs(got["observed_occupancy"] * 255 - single).mean()
        > 3 * np.abs(got["observed_occupancy"] * 255 - occ).mean()
    )
    flow = np.clip(np.round(want["flow"][0].numpy()), -128, 127)
    assert np.abs(got["flow"] - flow).max() <= 1.0

    # pictures of the first scenario: 8 PNGs, a GIF and the overlay filmstrip, with the road under them
    assert sorted(p.name for p in pics.iterdir()) == sorted(
        [f"{ids[0]}_wp{k}.png" for k in range(1, 9)] + [f"{ids[0]}.gif", f"{ids[0]}_overlay.png"])
    from PIL import Image

    frame = np.asarray(Image.open(pics / f"{ids[0]}_wp1.png").convert("RGB"))
    road = np.array([int(round(c * 255)) for c in viz_style.ROAD])
    assert (np.abs(frame.astype(int) - road).max(axis=-1) == 0).mean() > 0.005  # the road layer is drawn

    # occflow-data evaluate accepts the files and scores both scenarios
    ev = CliRunner().invoke(occflow_cli, ["evaluate", "--shards", str(shards), "--predictions", str(files[0]),
                                          "--predictions", str(files[1]), "--json"], catch_exceptions=False)
    assert ev.exit_code == 0, ev.output
    result = json.loads(ev.output.strip().splitlines()[-1])
    assert sorted(result["per_scenario"]) == sorted([ids[0], ids[2]])
    assert 0.0 <= result["vehicles_flow_warped_occupancy_auc"] <= 1.0


def test_grid_mismatch_is_a_clear_error(setup, tmp_path):
    root, shards, _ = setup
    model = create_model("swin", "tiny", "paper")
    ckpt = save_checkpoint(tmp_path / "paper.pt", {"model": model.state_dict(),
                                                   "model_args": dict(variant="swin", preset="tiny", grid="paper")})
    from hope_model.inference.predict import PredictConfig, predict

    with pytest.raises(SchemaMismatchError, match="grid preset 'paper', the dataset is at 'challenge'"):
        predict(PredictConfig(checkpoints=(str(ckpt),), shards=str(shards), out=str(tmp_path / "o"), progress=False))


def test_render_with_an_id_that_is_a_path_stays_inside(setup, tmp_path):
    """hope-predict --render on a dataset whose scenario id is a path: every picture lands inside --render."""
    from occflow_data.schema.ids import id_filename

    root, _, ckpts = setup
    h = train_data
    sample = h.rasterized_samples(1, seed=12)[0]
    sample["scenario_id"] = "../../escape"
    shards = h.write_dataset(tmp_path / "data" / "ds", [sample], "webdataset")
    pics = tmp_path / "data" / "pics"
    res = CliRunner().invoke(predict_main, ["--checkpoint", str(ckpts[0]), "--shards", str(shards), "--out",
                                            str(tmp_path / "data" / "sub"), "--render", str(pics), "--device", "cpu",
                                            "--quiet"])
    assert res.exit_code == 0, res.output
    name = id_filename("../../escape")
    assert sorted(p.name for p in pics.iterdir()) == sorted([f"{name}_wp{k}.png" for k in range(1, 9)]
                                                              + [f"{name}.gif", f"{name}_overlay.png"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]
    assert sorted(p.name for p in (tmp_path / "data").iterdir()) == ["ds", "pics", "sub"]
    assert read_submission(tmp_path / "data" / "sub").keys() == {"../../escape"}


def test_a_dataset_listing_a_scenario_twice_is_refused_before_any_work(setup, tmp_path):
    root, _, ckpts = setup
    h = train_data
    samples = h.rasterized_samples(2, seed=13)
    samples[1]["scenario_id"] = samples[0]["scenario_id"]
    shards = h.write_dataset(tmp_path / "ds", samples, "webdataset")
    res = CliRunner().invoke(predict_main, ["--checkpoint", str(ckpts[0]), "--shards", str(shards), "--out",
                                            str(tmp_path / "sub"), "--device", "cpu", "--quiet"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert res.stderr.strip().splitlines() == [
        f"Error: {shards / 'manifest.parquet'}: 1 scenario id(s) held by more than one sample (first: "
        f"{samples[0]['scenario_id']} in manifest rows 0 and 1): a dataset must hold each scenario once "
        "(re-rasterize it)"]
    assert not (tmp_path / "sub").exists()


def test_pictures_draw_the_road_a_model_does_not_read(setup, tmp_path):
    """A model without enriched inputs reads occupancy + road_all only (the road edges zeroed); its pictures still
    draw the dataset's road: pixel for pixel the picture of its prediction over the full-channel input."""
    from PIL import Image

    from hope_model.model.inputs import model_channels
    from hope_model.inference.predict import PredictConfig, iter_predictions, load_model, predict
    from occflow_data.schema.grids import get_grid
    from occflow_data.viz import Scene, context_planes, save_prediction_pictures
    from occflow_data.viz.scene import ROAD_EDGE_CHANNELS

    _, shards, _ = setup
    torch.manual_seed(3)
    args = dict(variant="swin", preset="tiny", grid="challenge", enriched_inputs=False)
    ckpt = save_checkpoint(tmp_path / "plain.pt", {"model": create_model(**args).state_dict(), "model_args": args})
    model = load_model(ckpt)
    channels = model_channels(model.hope_cfg)
    assert not set(ROAD_EDGE_CHANNELS) & set(channels)  # the model's input has no road edge
    cfg = PredictConfig(checkpoints=(str(ckpt),), shards=str(shards), out=str(tmp_path / "sub"), device="cpu",
                        batch_size=1, render_dir=str(tmp_path / "pics"), render_limit=1, progress=False)
    predict(cfg)

    sid, pred, truth, _ = next(iter_predictions(cfg, [model], torch.device("cpu")))
    ids = open_dataset(shards, columns=["scenario_id"])
    row = [ids[i]["scenario_id"] for i in range(len(ids))].index(sid)
    full = open_dataset(shards)[row]
    assert full["scenario_id"] == sid and full["input_2d"][list(ROAD_EDGE_CHANNELS)].any()
    as_read = open_dataset(shards, channels=channels, zero_others=True)[row]["input_2d"]  # what the model sees
    pictures = {}
    for name, x in (("full", full["input_2d"]), ("as_read", as_read)):
        scene = Scene(sid, get_grid("challenge"), context_planes(x), truth=truth)
        pictures[name] = save_prediction_pictures(tmp_path / name, scene, pred)
    edge = np.array([int(round(c * 255)) for c in viz_style.ROAD_EDGE])

    def png(path):
        return np.asarray(Image.open(path).convert("RGB")).astype(int)

    for k in (0, 7):
        got, want = png(tmp_path / "pics" / f"{sid}_wp{k + 1}.png"), png(pictures["full"][k])
        np.testing.assert_array_equal(got, want)
        # the road edges are drawn: many more road-edge pixels than over the model's own input (legend only)
        edges = int((got == edge).all(axis=-1).sum())
        assert edges > 10 * int((png(pictures["as_read"][k]) == edge).all(axis=-1).sum()) > 0


def test_the_method_name_says_what_the_switches_built():
    """A checkpoint of the regnet factory with use_3d switched on is a HOPE-3D model, and is named so."""
    from hope_model.inference.predict import LoadedModel, PredictConfig, _submission_defaults
    from hope_model.model.registry import model_config

    args = dict(variant="regnet", preset="tiny", grid="challenge", use_3d=True)
    m = LoadedModel(Path("a.pt"), torch.nn.Linear(2, 3), args, model_config(**args))
    d = _submission_defaults(PredictConfig(("a.pt",), "ds", "o"), [m])
    assert d["unique_method_name"] == "HOPE-3d-tiny" and "(1 checkpoint(s): 3d-tiny)" in d["description"]
