"""Torch twin of `occflow_data.metrics`: the SPEC §4 occupancy-flow metrics on tensors (CPU or GPU), for validation
during training. Same arithmetic as the numpy version (Keras' PR-AUC buckets and interpolation in float32, the
official bilinear warp, the skip rules, the mean of per-scenario metrics), vectorized over the batch, no host syncs.

Inputs are probabilities, not logits: apply a sigmoid to the model's `*_logits` outputs first.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
import torch.nn.functional as F

from occflow_data.metrics import METRIC_NAMES, NUM_THRESHOLDS, PRED_KEYS, TRUE_KEYS

_PAD = 2  # zero borders of the official warp (see occflow_data/metrics/warp.py)


def pr_auc_torch(true: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
    """Keras' interpolated PR-AUC (100 thresholds) over the last two axes; labels true != 0; float32 [...]."""
    lead = pred.shape[:-2]
    n = math.prod(lead)
    b = pred.float().clamp(0.0, 1.0)  # a new tensor: the in-place steps below leave `pred` alone
    b.mul_(NUM_THRESHOLDS - 1).ceil_().sub_(1.0).clamp_min_(0.0)
    idx = b.long().reshape(n, -1)
    idx.add_((torch.arange(n, device=pred.device) * NUM_THRESHOLDS)[:, None]).mul_(2)
    idx.add_((true != 0).reshape(n, -1))
    idx = idx.reshape(-1)
    hist = torch.bincount(idx, minlength=n * NUM_THRESHOLDS * 2).reshape(*lead, NUM_THRESHOLDS, 2)
    tp = hist[..., 1].flip(-1).cumsum(-1).flip(-1).float()
    fp = hist[..., 0].flip(-1).cumsum(-1).flip(-1).float()
    fn = tp[..., :1] - tp
    zero, one = tp.new_zeros(()), tp.new_ones(())
    dtp = tp[..., :-1] - tp[..., 1:]
    pp = tp + fp
    dp = (pp[..., :-1] - pp[..., 1:]).clamp_min(0.0)
    prec_slope = torch.where(dp == 0, zero, dtp / dp)
    intercept = tp[..., 1:] - prec_slope * pp[..., 1:]
    p_next = pp[..., 1:].clamp_min(0.0)
    ratio = torch.where(p_next == 0, zero, pp[..., :-1] / p_next)
    safe_p_ratio = torch.where((pp[..., :-1] > 0) & (pp[..., 1:] > 0), ratio, one)
    num = prec_slope * (dtp + intercept * torch.log(safe_p_ratio))
    den = (tp[..., 1:] + fn[..., 1:]).clamp_min(0.0)
    return torch.where(den == 0, zero, num / den).sum(-1)


def soft_iou_torch(true: torch.Tensor, pred: torch.Tensor) -> torch.Tensor:
    """Soft IoU over the last two axes (means in float64, then float32 as the reference); float32 [...]."""
    inter = (pred.float() * true.float()).mean((-2, -1), dtype=torch.float64).float()
    t = true.mean((-2, -1), dtype=torch.float64).float()
    p = pred.mean((-2, -1), dtype=torch.float64).float()
    den = (p + t) - inter
    return torch.where(den == 0, torch.zeros_like(den), inter / den)


def flow_epe_torch(true_flow: torch.Tensor, pred_flow: torch.Tensor) -> torch.Tensor:
    """Mean end-point error over cells with true flow != (0, 0); [..., H, W, 2] -> float32 [...]."""
    tx, ty = true_flow[..., 0].float().contiguous(), true_flow[..., 1].float().contiguous()
    mask = (tx != 0) | (ty != 0)
    dx = tx - pred_flow[..., 0].float()
    dy = ty - pred_flow[..., 1].float()
    epe = dx.mul_(dx).add_(dy.mul_(dy)).sqrt_().mul_(mask)
    total = epe.sum((-2, -1), dtype=torch.float64).float()
    count = mask.sum((-2, -1)).float()
    return torch.where(count == 0, torch.zeros_like(total), total / count)


def _axis_query(index: torch.Tensor, offset: torch.Tensor, size_padded: int) -> tuple[torch.Tensor, torch.Tensor]:
    q = (index + offset).add_(1.0).add_(1.0)  # two float32 additions, as the reference does
    floor = torch.floor(q).clamp_(0.0, float(size_padded - 2))
    alpha = q.sub_(floor).clamp_(0.0, 1.0)
    return floor.long(), alpha


def warp_flow_origin_torch(origin: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """Bilinear sample of origin [..., H, W] at (col + dx, row + dy), zeros outside; flow [..., H, W, 2]."""
    *lead, h, w = origin.shape
    n = math.prod(lead)
    hp, wp = h + 2 * _PAD, w + 2 * _PAD
    flat = F.pad(origin.float().reshape(n, h, w), (_PAD, _PAD, _PAD, _PAD)).reshape(-1)
    flow = flow.float().reshape(n, h, w, 2)
    cols = torch.arange(w, dtype=torch.float32, device=origin.device)[None, None, :]
    rows = torch.arange(h, dtype=torch.float32, device=origin.device)[None, :, None]
    x0, ax = _axis_query(cols, flow[..., 0].contiguous(), wp)
    y0, ay = _axis_query(rows, flow[..., 1].contiguous(), hp)
    base = y0.mul_(wp).add_(x0).add_((torch.arange(n, device=origin.device) * (hp * wp))[:, None, None])
    tl, tr = flat.take(base), flat.take(base + 1)
    bl, br = flat.take(base + wp), flat.take(base + wp + 1)
    top = tr.sub_(tl).mul_(ax).add_(tl)
    bottom = br.sub_(bl).mul_(ax).add_(bl)
    return bottom.sub_(top).mul_(ay).add_(top).reshape(origin.shape)


def _check(arrays: Mapping[str, torch.Tensor], keys: tuple[str, ...], which: str) -> None:
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ValueError(f"{which} lacks {missing}; it needs {list(keys)}")
    ref = tuple(arrays["observed_occupancy"].shape)
    if len(ref) != 4:
        raise ValueError(f"{which}['observed_occupancy'] must have shape [B, K, H, W] (K waypoints), got {ref}")
    for k in keys:
        want = ref + (2,) if k == "flow" else ref
        if tuple(arrays[k].shape) != want:
            raise ValueError(f"{which}[{k!r}] must have shape {want}, got {tuple(arrays[k].shape)}")


@torch.no_grad()
def waypoint_metrics_torch(
    true: Mapping[str, torch.Tensor], pred: Mapping[str, torch.Tensor]
) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Every SPEC §4 metric per scenario and waypoint: name -> (value float32 [B, K], valid bool [B, K])."""
    _check(true, TRUE_KEYS, "true")
    _check(pred, PRED_KEYS, "pred")
    t_obs, t_occ = true["observed_occupancy"].float(), true["occluded_occupancy"].float()
    p_obs, p_occ = pred["observed_occupancy"].float(), pred["occluded_occupancy"].float()
    has_obs = t_obs.amax((-2, -1)) > 0
    has_occ = t_occ.amax((-2, -1)) > 0
    ones = torch.ones_like(has_obs[:, :1])
    has_flow = (has_obs & torch.cat([ones, has_obs[:, :-1]], 1)) | (has_occ & torch.cat([ones, has_occ[:, :-1]], 1))
    t_all = (t_obs + t_occ).clamp(0.0, 1.0)
    grounded = (p_obs + p_occ).clamp(0.0, 1.0) * warp_flow_origin_torch(true["flow_origin_occupancy"], pred["flow"])
    return {
        "vehicles_observed_auc": (pr_auc_torch(t_obs, p_obs), has_obs),
        "vehicles_observed_iou": (soft_iou_torch(t_obs, p_obs), has_obs),
        "vehicles_occluded_auc": (pr_auc_torch(t_occ, p_occ), has_occ),
        "vehicles_occluded_iou": (soft_iou_torch(t_occ, p_occ), has_occ),
        "vehicles_flow_epe": (flow_epe_torch(true["flow"], pred["flow"]), has_flow),
        "vehicles_flow_warped_occupancy_auc": (pr_auc_torch(t_all, grounded), has_flow),
        "vehicles_flow_warped_occupancy_iou": (soft_iou_torch(t_all, grounded), has_flow),
    }


@torch.no_grad()
def per_scenario_metrics_torch(
    true: Mapping[str, torch.Tensor], pred: Mapping[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """name -> float64 [B]: each scenario's mean over its non-skipped waypoints (0 where none)."""
    out = {}
    for name, (value, valid) in waypoint_metrics_torch(true, pred).items():
        total = torch.where(valid, value, torch.zeros_like(value)).sum(-1)
        count = valid.sum(-1)
        out[name] = torch.where(
            count > 0, total.double() / count.clamp_min(1), torch.zeros_like(total, dtype=torch.float64)
        )
    assert tuple(out) == METRIC_NAMES
    return out


@torch.no_grad()
def occupancy_flow_metrics_torch(
    true: Mapping[str, torch.Tensor], pred: Mapping[str, torch.Tensor]
) -> dict[str, torch.Tensor]:
    """SPEC §4 metrics, the mean over the batch of per-scenario metrics, as float64 scalar tensors.

    Args:
      true: observed_occupancy, occluded_occupancy, flow_origin_occupancy [B, K, H, W], flow [B, K, H, W, 2].
      pred: observed_occupancy, occluded_occupancy [B, K, H, W] (probabilities), flow [B, K, H, W, 2] (dx, dy px).

    Returns:
      METRIC_NAMES -> scalar tensor on the inputs' device.

    Raises:
      ValueError: on a missing key or a wrong shape.
    """
    return {name: v.mean() for name, v in per_scenario_metrics_torch(true, pred).items()}
