from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit.py"


@pytest.mark.slow
def test_tiny_model_overfits_four_samples():
    spec = importlib.util.spec_from_file_location("overfit_benchmark", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.run_overfit("3d", steps=300)
    assert res["final"]["vehicles_observed_auc"] > 0.9
