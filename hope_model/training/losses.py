"""HOPE's losses (report §Losses), vehicles only.

All terms are means over pixels (batch x K waypoints x 256 x 256), which is what the report's weights
(occ 500, traced 500) compensate for; the flow term is a mean over the occupied pixels it is weighted by:

- occupancy: lambda_obs * F(observed) + lambda_occ * F(occluded), F = sigmoid focal loss (Lin et al.,
  alpha, gamma from the config; binary cross-entropy when `focal` is off);
- flow: sum over (dx, dy) of smooth-L1(pred - true), weighted per pixel by w = clip(O_obs + O_occ, 0, 1),
  divided by max(sum w, 1);
- traced: W_k = true flow-origin occupancy at k warped by the predicted flow F_k, p = W_k * clip(sigmoid(obs) +
  sigmoid(occ), 0, 1), against clip(O_obs + O_occ, 0, 1): lambda_ce * CE(p) + lambda_f * focal(p). It trains both
  the occupancy and (through the warp) the flow; the flow's part is bounded per cell (see `traced_loss`);
- prob: the model's KL output (already averaged over pixels and scales).

total = occ_weight * occupancy + flow_weight * flow + traced_weight * traced + prob_weight * kl.

Every loss function runs in float32 with autocast off, whatever region it is called from (`hope_model.model.amp`): the
model's bf16 / fp16 outputs are cast on the way in.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from occflow_data.schema.sample import gt_key

from ..model.amp import float32_outside_autocast
from ..model.config import HopeConfig
from .warp import warp_bilinear

PROB_EPS = 1e-6


@float32_outside_autocast
def sigmoid_focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0):
    """Mean of -a_t (1 - p_t)^gamma log p_t, p = sigmoid(logits) (a_t = alpha for positives, 1 - alpha else)."""
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * target + (1 - p) * (1 - target)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * target + (1 - alpha) * (1 - target))
    return loss.mean()


@float32_outside_autocast
def probability_focal_loss(p: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0):
    """`sigmoid_focal_loss` on probabilities p (clamped to [eps, 1 - eps])."""
    p = p.clamp(PROB_EPS, 1 - PROB_EPS)
    ce = -(target * torch.log(p) + (1 - target) * torch.log(1 - p))
    p_t = p * target + (1 - p) * (1 - target)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = loss * (alpha * target + (1 - alpha) * (1 - target))
    return loss.mean()


@float32_outside_autocast
def probability_cross_entropy(p: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean binary cross-entropy of probabilities p (clamped to [eps, 1 - eps])."""
    return F.binary_cross_entropy(p.clamp(PROB_EPS, 1 - PROB_EPS), target)


@float32_outside_autocast
def occupancy_loss(logits: torch.Tensor, target: torch.Tensor, cfg: HopeConfig) -> torch.Tensor:
    """Focal (or, with focal off, binary cross-entropy) loss of occupancy logits, mean over pixels."""
    if cfg.focal:
        return sigmoid_focal_loss(logits, target, cfg.focal_alpha, cfg.focal_gamma)
    return F.binary_cross_entropy_with_logits(logits, target)


@float32_outside_autocast
def flow_loss(pred: torch.Tensor, true: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """sum(weight * smoothL1 summed over (dx, dy)) / max(sum(weight), 1); pred, true [..., 2], weight [...]."""
    per_pixel = F.smooth_l1_loss(pred, true, reduction="none").sum(-1)
    return (per_pixel * weight).sum() / weight.sum().clamp_min(1.0)


def bounded_flow_path(warped: torch.Tensor, confidence: torch.Tensor, floor: float) -> torch.Tensor:
    """`warped` in value; its gradient scaled per cell by min(1, confidence / floor) (confidence detached).

    With confidence = p_true, the probability the traced prediction gives the true label (p where the truth is
    occupied, 1 - p where it is empty): -log p_true, through p = W O, has d/dW = -O / p_true (+ the same for 1 - p),
    unbounded where the flow lands just off an object (or just on one where the truth is empty); the scale turns
    that into -O / max(p_true, floor), at most 1 / floor, and leaves every cell with p_true >= floor exact. With
    confidence = p_true / O the cell's gradient is clipped at 1 / floor instead: -min(O / p_true, 1 / floor).
    """
    if floor <= 0:
        return warped
    w = warped.detach()
    scale = (confidence.detach() / floor).clamp(max=1.0)
    return w + (warped - w) * scale


@float32_outside_autocast
def traced_loss(outputs: dict, origin: torch.Tensor, true_occ: torch.Tensor, cfg: HopeConfig) -> torch.Tensor:
    """lambda_ce * CE + lambda_f * focal of warp(origin, pred flow) * pred occupancy against true occupancy.

    The value and the occupancy's gradient are the report's. The flow's gradient, through the warp, is
    d(-log p_true)/dF = -(O / p_true) dW/dF, unbounded where the flow lands just short of an object (W -> 0): at
    init a few cells carry almost all of it, far more than the flow term's (benchmarks/traced_gradient.py measures
    how much). With `traced_flow_floor` > 0 each cell's gradient on the flow path is bounded (`bounded_flow_path`):
    "probability" (`traced_flow_bound`) scales it by min(1, p_true / floor), which also shrinks it wherever the
    occupancy O is still small (on objects p_true = W O); "clip" clips it at 1 / floor, exact wherever it is below
    (on objects: min(1, W / floor), whatever O). `traced_flow_floor=0` is the report's exact gradient;
    `traced_flow_gradient=False` detaches the flow (the loss then trains only the occupancy).
    """
    pred_occ = (
        torch.sigmoid(outputs["observed_occupancy_logits"]) + torch.sigmoid(outputs["occluded_occupancy_logits"])
    ).clamp(0, 1)
    if not cfg.traced_flow_gradient:
        warped = warp_bilinear(origin, outputs["flow"].detach())
    else:
        warped = warp_bilinear(origin, outputs["flow"])
        p = (warped.detach() * pred_occ.detach()).clamp(PROB_EPS, 1 - PROB_EPS)
        p_true = p * true_occ + (1 - p) * (1 - true_occ)
        if cfg.traced_flow_bound == "clip":  # |d CE / dW| = O / p_true per cell, clipped at 1 / floor
            p_true = p_true / pred_occ.detach().clamp_min(PROB_EPS)
        warped = bounded_flow_path(warped, p_true, cfg.traced_flow_floor)
    p = warped * pred_occ
    return cfg.traced_ce_weight * probability_cross_entropy(p, true_occ) + cfg.traced_focal_weight * (
        probability_focal_loss(p, true_occ, cfg.focal_alpha, cfg.focal_gamma)
    )


@float32_outside_autocast
def hope_loss(outputs: dict, batch: dict, cfg: HopeConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """The weighted HOPE loss.

    Args:
        outputs: HopeModel output (observed/occluded_occupancy_logits [B,K,256,256], flow [B,K,256,256,2], kl []).
        batch: with gt_vehicles_{observed_occupancy, occluded_occupancy, flow_origin_occupancy, flow}.
        cfg: loss switches and weights.

    Returns:
        (total, parts): parts has the weighted terms "occupancy", "flow", "traced", "kl" (summing to "total") and
        the unweighted "observed_occupancy", "occluded_occupancy", as floats.
    """
    obs = batch[gt_key("vehicles", "observed_occupancy")].float()
    occ = batch[gt_key("vehicles", "occluded_occupancy")].float()
    true_flow = batch[gt_key("vehicles", "flow")].float()
    true_occ = (obs + occ).clamp(0, 1)

    l_obs = occupancy_loss(outputs["observed_occupancy_logits"], obs, cfg)
    l_occ = occupancy_loss(outputs["occluded_occupancy_logits"], occ, cfg)
    terms = {
        "occupancy": cfg.occ_weight * (cfg.observed_weight * l_obs + cfg.occluded_weight * l_occ),
        "flow": cfg.flow_weight * flow_loss(outputs["flow"], true_flow, true_occ),
    }
    if cfg.traced:
        origin = batch[gt_key("vehicles", "flow_origin_occupancy")].float()
        terms["traced"] = cfg.traced_weight * traced_loss(outputs, origin, true_occ, cfg)
    else:
        terms["traced"] = true_occ.new_zeros(())
    terms["kl"] = cfg.prob_weight * outputs["kl"] if cfg.latent else true_occ.new_zeros(())
    total = sum(terms.values())
    parts = {k: float(v.detach()) for k, v in terms.items()}
    parts.update(
        total=float(total.detach()), observed_occupancy=float(l_obs.detach()), occluded_occupancy=float(l_occ.detach())
    )
    return total, parts
