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
