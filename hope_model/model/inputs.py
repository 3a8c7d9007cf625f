"""What a HOPE model reads of a sample: its sample keys and input_2d channels, so the loaders of hope-train and
hope-predict read and decode nothing else (one definition for both)."""

from __future__ import annotations

import torch

from occflow_data.schema import gt_key

TRUTH_FIELDS = ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")  # of the vehicles


def input_columns(hope_cfg) -> list[str]:
    """Sample keys of the model's inputs and the scenario id (the sparse 3D input only with the 3D encoder)."""
    cols = ["scenario_id", "input_2d"]
    if hope_cfg.use_3d:
        cols += ["input_3d_coords", "input_3d_feats"]
    return cols


def truth_columns() -> list[str]:
    """Sample keys of the ground truth the loss and the metrics read (the vehicles' occupancies and flow)."""
    return [gt_key("vehicles", f) for f in TRUTH_FIELDS]


def model_columns(hope_cfg) -> list[str]:
    """Sample keys the model and its loss read."""
    return input_columns(hope_cfg) + truth_columns()


def model_channels(hope_cfg) -> list[int] | None:
    """input_2d channels the model reads (None: all 98); without enriched inputs only occupancy and road_all,
    so the loaders read and decode only those channel groups (the others stay +0.0)."""
    if getattr(hope_cfg, "enriched_inputs", True):
        return None
    from .hope import basic_input_mask

    return [int(c) for c in torch.nonzero(basic_input_mask()).flatten().tolist()]
