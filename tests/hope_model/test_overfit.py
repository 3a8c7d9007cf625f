from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit.py"


@pytest.mark.slow
def test_tiny_model_overfits_four_synthetic_scenes():
    """Issue 8: a tiny model fits 4 rasterized synthetic scenes; observed AUC > 0.9 in eval mode (present mean)."""
    spec = importlib.util.spec_from_file_location("overfit_benchmark", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.run_overfit("swin", steps=300)
    assert res["history"][0]["observed_auc"] < 0.5  # it starts far from a fit
    assert res["final"]["vehicles_observed_auc"] > 0.9
