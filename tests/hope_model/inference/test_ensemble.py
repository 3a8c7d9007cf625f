"""Ensembles average probabilities and flows with normalized weights."""

from __future__ import annotations

import pytest
import torch

from hope_model import create_model
from hope_model.inference import tta
from hope_model.inference.ensemble import ensemble, normalized_weights, parse_weights
from occflow_data.schema import channels as ch


def test_weights_are_normalized_and_checked():
    assert normalized_weights([3, 1], 2) == [0.75, 0.25]
    assert normalized_weights(None, 4) == [0.25] * 4
    assert parse_weights("0.6, 0.4") == [0.6, 0.4]
    with pytest.raises(ValueError, match="2 ensemble weights for 3"):
        normalized_weights([1, 1], 3)
    with pytest.raises(ValueError, match=">= 0"):
        normalized_weights([1, -1], 2)
    with pytest.raises(ValueError, match="comma-separated"):
        parse_weights("0.6;0.4")


def test_ensemble_of_two_real_models_is_their_weighted_mean():
    x = torch.zeros(1, 98, 256, 256)
    x[:, ch.VEHICLE_OCCUPANCY, 120:130, 100:104] = 1
    batch = {"input_2d": x}
    preds = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        preds.append(tta.predict(create_model("swin", "tiny", "challenge").eval(), batch, tta=False, input_size=256))
    assert not torch.equal(preds[0]["flow"], preds[1]["flow"])
    out = ensemble(preds, [3, 1])
    for k in ("observed_occupancy", "occluded_occupancy", "flow"):
        torch.testing.assert_close(out[k], 0.75 * preds[0][k] + 0.25 * preds[1][k], rtol=0, atol=1e-7)
    same = ensemble([preds[0]], None)
    assert torch.equal(same["flow"], preds[0]["flow"])
