"""The torch twin of the metrics equals the numpy version (and so the official values), scene by scene."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hope_model.training.metrics import (
    occupancy_flow_metrics_torch,
    per_scenario_metrics_torch,
    pr_auc_torch,
    warp_flow_origin_torch,
    waypoint_metrics_torch,
)
from occflow_data.metrics import METRIC_NAMES, compute_per_scenario_metrics, compute_waypoint_metrics, pr_auc
from occflow_data.metrics import warp_flow_origin

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "metrics"
CASES = ["blobs_0", "empty_waypoints", "flow_outside", "bucket_edges", "all_empty_truth"]


@pytest.fixture(scope="module")
def scenes():
    from occflow_testing import metric_scenes

    return metric_scenes


@pytest.fixture(scope="module")
def batch(scenes):
    built = [scenes.make_scene(n) for n in CASES]
    true = {k: np.stack([s[0][k] for s in built]) for k in built[0][0]}
    pred = {k: np.stack([s[1][k] for s in built]) for k in built[0][1]}
    return true, pred


def _torch(d: dict) -> dict:
    return {k: torch.from_numpy(v) for k, v in d.items()}


def test_waypoint_metrics_equal_numpy(batch):
    true, pred = batch
    ours = waypoint_metrics_torch(_torch(true), _torch(pred))
    ref = compute_waypoint_metrics(true, pred)
    assert tuple(ours) == METRIC_NAMES
    for n in METRIC_NAMES:
        value, valid = ours[n]
        assert value.dtype == torch.float32 and value.shape == (len(CASES), 8)
        np.testing.assert_array_equal(valid.numpy(), ref[n].valid)
        np.testing.assert_allclose(
            value.numpy(), ref[n].value, rtol=0, atol=2.5e-7 * max(1.0, np.abs(ref[n].value).max())
        )


def test_batch_means_equal_numpy_and_official(batch):
    true, pred = batch
    official = json.loads((FIXTURES / "official_metrics.json").read_text())["cases"]
    per = per_scenario_metrics_torch(_torch(true), _torch(pred))
    ref = compute_per_scenario_metrics(true, pred)
    for n in METRIC_NAMES:
        assert per[n].shape == (len(CASES),)
        for i, case in enumerate(CASES):
            assert float(per[n][i]) == pytest.approx(ref[i][n], abs=1e-6)
            assert float(per[n][i]) == pytest.approx(official[case]["metrics"][n], abs=1e-5)
    two = {k: v[:2] for k, v in true.items()}, {k: v[:2] for k, v in pred.items()}
    means = occupancy_flow_metrics_torch(_torch(two[0]), _torch(two[1]))
    for n in METRIC_NAMES:
        assert means[n].shape == () and means[n].dtype == torch.float64
        assert float(means[n]) == pytest.approx(np.mean([official[c]["metrics"][n] for c in CASES[:2]]), abs=1e-5)


def test_warp_is_bit_identical_to_the_official_one(batch):
    import hashlib

    true, pred = batch
    official = json.loads((FIXTURES / "official_metrics.json").read_text())["cases"]
    got = warp_flow_origin_torch(
        torch.from_numpy(true["flow_origin_occupancy"]), torch.from_numpy(pred["flow"])
    ).numpy()
    for i, case in enumerate(CASES):
        assert hashlib.sha256(np.ascontiguousarray(got[i]).tobytes()).hexdigest() == official[case]["warp_sha256"], case


def test_auc_and_warp_on_other_shapes():
    g = torch.Generator().manual_seed(0)
    true = (torch.rand(3, 5, 9, 11, generator=g) < 0.3).float()
    pred = torch.rand(3, 5, 9, 11, generator=g)
    np.testing.assert_allclose(pr_auc_torch(true, pred).numpy(), pr_auc(true.numpy(), pred.numpy()), atol=2.5e-7)
    flow = (torch.rand(3, 5, 9, 11, 2, generator=g) - 0.5) * 30
    # two kernels (torch ops vs numpy/cv2) of one formula: equal to float32 rounding, not guaranteed bit for bit
    np.testing.assert_allclose(warp_flow_origin_torch(pred, flow).numpy(), warp_flow_origin(pred.numpy(), flow.numpy()),
                               rtol=0, atol=1e-6)


def test_bad_shapes_raise():
    t = {k: torch.zeros(1, 8, 4, 4) for k in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy")}
    t["flow"] = torch.zeros(1, 8, 4, 4, 2)
    with pytest.raises(ValueError, match=r"pred\['flow'\] must have shape \(1, 8, 4, 4, 2\)"):
        waypoint_metrics_torch(t, {"observed_occupancy": t["observed_occupancy"],
                                   "occluded_occupancy": t["occluded_occupancy"], "flow": torch.zeros(1, 8, 4, 4)})
    with pytest.raises(ValueError, match=r"true lacks \['flow'\]"):
        waypoint_metrics_torch({k: v for k, v in t.items() if k != "flow"}, t)
