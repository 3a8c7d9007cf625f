"""Validation during training: the SPEC §4 challenge metrics computed on the training device.

The torch twin of the metrics (`hope_model.training.metrics`) scores each batch where the model ran: the per-scenario
values are summed on the device, summed across ranks with one all-reduce, and read back once at the end — no host copy
of predictions or ground truth per batch. The values equal `occflow_data.metrics.compute_per_scenario_metrics` on the
same predictions (tests/hope_model/training/test_validation.py).
"""

from __future__ import annotations

import torch
from torch import nn

from occflow_data.metrics import METRIC_NAMES
from occflow_data.schema import gt_key
from occflow_data.torch_adapters import to_device

from ..inference import tta as tta_mod
from .distributed import DistInfo, sync_buffers
from .metrics import per_scenario_metrics_torch

TRUTH_FIELDS = ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")


def truth_tensors(batch: dict, agent_class: str = "vehicles") -> dict[str, torch.Tensor]:
    """The ground truth of a batch as the metrics take it, where the batch is ([B, K, 256, 256(, 2)] tensors)."""
    return {f: batch[gt_key(agent_class, f)] for f in TRUTH_FIELDS}


@torch.no_grad()
def evaluate(
    model: nn.Module,
    loader,
    device: torch.device,
    autocast,
    *,
    tta: bool = False,
    tta_weight: float = tta_mod.TTA_FLOW_WEIGHT,
    input_size: int | None = None,
    all_reduce=None,
) -> dict[str, float]:
    """Mean per-scenario challenge metrics (SPEC §4 names) over the loader, summed across ranks.

    Args:
        model: the (unwrapped) model; put in eval mode for the pass and restored after.
        loader: yields collated batches (packed or dense), moved to `device` here.
        autocast: a zero-argument context-manager factory (the training loop's).
        tta: predict with test-time augmentation (a model trained for Table 2's TTA row).
        input_size: the input grid's size in pixels (needed for TTA with the sparse 3D input).
        all_reduce: callable summing a float64 tensor across ranks in place (None: one process).

    Returns:
        METRIC_NAMES -> mean over all scenarios, and num_scenarios.
    """
    was_training = model.training
    model.eval()
    sums = torch.zeros(len(METRIC_NAMES) + 1, dtype=torch.float64, device=device)
    for batch in loader:
        batch = to_device(batch, device)
        with autocast():
            pred = tta_mod.predict(model, batch, tta=tta, input_size=input_size or 0, weight=tta_weight)
        per = per_scenario_metrics_torch(truth_tensors(batch), pred)
        sums[:-1] += torch.stack([per[name].sum() for name in METRIC_NAMES])
        sums[-1] += per[METRIC_NAMES[0]].numel()
    model.train(was_training)
    if all_reduce is not None:
        all_reduce(sums)
    values = sums.cpu().tolist()  # the one host read
    n = max(1.0, values[-1])
    out = {name: values[i] / n for i, name in enumerate(METRIC_NAMES)}
    out["num_scenarios"] = int(values[-1])
    return out


def validate_model(model: nn.Module, eval_loader, dist: DistInfo, autocast, hope_cfg) -> dict | None:
    """The challenge metrics on the validation loader (None without one), every rank's buffers rank 0's."""
    if eval_loader is None:
        return None
    sync_buffers(model, dist)
    return evaluate(model, eval_loader, dist.device, autocast, tta=hope_cfg.tta, tta_weight=hope_cfg.tta_weight,
                    input_size=model.grid.input_size,
                    all_reduce=torch.distributed.all_reduce if dist.enabled else None)
