from __future__ import annotations

import pytest


@pytest.mark.slow
def test_tiny_model_overfits_four_synthetic_scenes():
    """Issue 8: a tiny model fits 4 rasterized synthetic scenes; observed AUC > 0.9 in eval mode (present mean)."""
    from benchmarks.overfit import run_overfit

    res = run_overfit("swin", steps=300)
    assert res["history"][0]["observed_auc"] < 0.5  # it starts far from a fit
    assert res["final"]["vehicles_observed_auc"] > 0.9
