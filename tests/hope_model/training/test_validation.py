"""hope-train's validation (torch metrics on the device) gives the numpy metrics of the same predictions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hope_model import create_model
from hope_model.checkpoint import load_checkpoint
from hope_model.training.train import train
from hope_model.training.train_config import config_from_dict
from hope_model.inference.tta import predict
from hope_model.training.validation import evaluate
from occflow_data.metrics import METRIC_NAMES, compute_per_scenario_metrics
from occflow_data.schema import gt_key
from occflow_data.torch_adapters import ShardDataset, collate_samples, to_device
from occflow_testing import train_data



@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("val")
    h = train_data
    return {
        "train": h.write_dataset(root / "train", h.rasterized_samples(2, seed=71), "zarr", per_shard=2),
        "val": h.write_dataset(root / "val", h.rasterized_samples(3, seed=72), "webdataset", per_shard=2),
    }


def numpy_metrics(model, val: Path, tta: bool) -> dict[str, float]:
    """Mean per-scenario metrics of `model`'s predictions, host-side with occflow_data.metrics (numpy)."""
    model.eval()
    ds = ShardDataset(val)
    rows = []
    for i in range(len(ds)):
        batch = to_device(collate_samples([ds[i]]), "cpu")
        pred = {k: v.numpy() for k, v in predict(model, batch, tta=tta, input_size=model.grid.input_size).items()}
        truth = {f: batch[gt_key("vehicles", f)].numpy()
                 for f in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")}
        rows += compute_per_scenario_metrics(truth, pred)
    return {n: float(np.mean([r[n] for r in rows])) for n in METRIC_NAMES}


def _loader(val: Path, batch_size: int = 2):
    from torch.utils.data import DataLoader

    ds = ShardDataset(val, packed=True)
    return DataLoader(ds, batch_size=batch_size, collate_fn=collate_samples)


@pytest.mark.parametrize("variant, tta", [("swin", False), ("3d", True)])
def test_device_validation_equals_the_numpy_metrics(data, variant, tta):
    torch.manual_seed(0)
    model = create_model(variant, "tiny", "challenge")
    with torch.no_grad():  # a model that predicts something: occupancy logits near 0, flows of a few pixels
        model.heads.occupancy[-1].bias.fill_(0.0)
        model.heads.flow[-1].bias.normal_(0, 0.3)
    ours = evaluate(model, _loader(data["val"]), torch.device("cpu"), lambda: torch.autocast("cpu", enabled=False),
                    tta=tta, input_size=model.grid.input_size)
    ref = numpy_metrics(model, data["val"], tta)
    assert ours["num_scenarios"] == 3
    for n in METRIC_NAMES:
        assert ours[n] == pytest.approx(ref[n], abs=2e-6), n
    assert 0 < ours["vehicles_flow_warped_occupancy_auc"] < 1 and ours["vehicles_flow_epe"] > 0


def test_the_eval_line_of_a_training_run_is_the_numpy_metrics_of_its_weights(data, tmp_path):
    run = tmp_path / "run"
    cfg = config_from_dict({"out": str(run), "max_steps": 1, "seed": 2, "log_every": 1, "ckpt_every": 1,
                            "progress": False, "deterministic": True,
                            "data": {"shards": str(data["train"]), "val_shards": str(data["val"]), "batch_size": 2}})
    train(cfg)
    (ev,) = [e for e in map(json.loads, (run / "metrics.jsonl").read_text().splitlines()) if e.get("event") == "eval"]
    ck = load_checkpoint(run / "last.pt")
    model = create_model(**ck["model_args"])
    model.load_state_dict(ck["model"])
    ref = numpy_metrics(model, data["val"], tta=False)
    assert ev["num_scenarios"] == 3
    for n in METRIC_NAMES:
        assert ev[n] == pytest.approx(ref[n], abs=2e-6), n
