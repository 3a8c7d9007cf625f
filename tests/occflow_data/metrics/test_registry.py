"""The name -> metric registry."""

from __future__ import annotations

import pytest

from occflow_data.metrics import METRIC_NAMES, get_metric, metric_names, register_metric


def test_registered_names_are_spec_names_in_order():
    assert metric_names() == METRIC_NAMES


def test_duplicate_registration_raises():
    with pytest.raises(ValueError, match="'vehicles_flow_epe' is already registered"):
        register_metric("vehicles_flow_epe")(lambda x: None)
    assert metric_names() == METRIC_NAMES


def test_unknown_name_raises_with_the_choices():
    with pytest.raises(ValueError, match=r"unknown metric 'vehicle_auc'; registered: \['vehicles_observed_auc'"):
        get_metric("vehicle_auc")
    assert callable(get_metric("vehicles_observed_auc"))


def test_the_layers_import_one_way():
    """result, inputs -> waypoint_scores -> registry -> occupancy_flow: no module imports one above it."""
    import ast
    from pathlib import Path

    import occflow_data.metrics as pkg

    order = ["result", "inputs", "auc", "warp", "waypoint_scores", "registry", "occupancy_flow"]
    for i, name in enumerate(order):
        tree = ast.parse((Path(pkg.__file__).parent / f"{name}.py").read_text())
        siblings = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 1 and n.module}
        assert siblings <= set(order[:i]), (name, siblings - set(order[:i]))


def test_a_registered_metric_sees_the_checked_inputs():
    import numpy as np

    from occflow_data.metrics import MetricResult, compute_waypoint_metrics
    from occflow_data.metrics import registry

    @register_metric("test_observed_mass")
    def mass(x):
        v = x.pred_observed.sum(axis=(-2, -1)).astype(np.float32)
        return MetricResult(v, np.ones(v.shape, bool))

    try:
        z = np.zeros((1, 8, 4, 4), np.float32)
        true = {"observed_occupancy": z, "occluded_occupancy": z, "flow_origin_occupancy": z,
                "flow": np.zeros((1, 8, 4, 4, 2), np.float32)}
        pred = {"observed_occupancy": z + 0.5, "occluded_occupancy": z, "flow": true["flow"]}
        res = compute_waypoint_metrics(true, pred, ["test_observed_mass", "vehicles_observed_iou"])
        assert res["test_observed_mass"].value.tolist() == [[8.0] * 8]
        assert metric_names() == METRIC_NAMES + ("test_observed_mass",)
        assert get_metric("vehicles_observed_iou")(registry.WaypointInputs(
            z, z, z, true["flow"], z + 0.5, z, true["flow"])).value.shape == (1, 8)
    finally:
        registry._REGISTERED.pop("test_observed_mass")
