"""The metrics' inputs: true and predicted grids of a batch, checked once (keys, shapes, float32, C order)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..schema.sample import gt_key

TRUE_KEYS = ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")
PRED_KEYS = ("observed_occupancy", "occluded_occupancy", "flow")


@dataclass(frozen=True)
class WaypointInputs:
    """True and predicted grids of B scenarios, float32; occupancies [B, K, H, W], flows [B, K, H, W, 2] (dx, dy).

    K is the dataset's waypoint count (8 for WOMD, 6 for Argoverse 2), taken from the arrays.

    `only_valid`: compute the built-in metrics only at the waypoints the skip rule keeps (0 elsewhere). A metric
    registered with `register_metric` is a function of these arrays.
    """

    true_observed: np.ndarray
    true_occluded: np.ndarray
    true_flow_origin: np.ndarray
    true_flow: np.ndarray
    pred_observed: np.ndarray
    pred_occluded: np.ndarray
    pred_flow: np.ndarray
    only_valid: bool = False


def _as_grids(arrays: Mapping[str, np.ndarray], keys: tuple[str, ...], which: str) -> dict[str, np.ndarray]:
    """Check keys and shapes ([B, K, H, W], flow [..., 2]); return C-contiguous float32 arrays (finiteness is checked
    plane by plane while scoring)."""
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ValueError(f"{which} lacks {missing}; it needs {list(keys)}")
    out = {k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in keys}
    ref = out["observed_occupancy"].shape
    if len(ref) != 4 or 0 in ref[1:]:
        raise ValueError(f"{which}['observed_occupancy'] must have shape [B, K, H, W], K >= 1 waypoints "
                         f"(H, W > 0), got {ref}")
    for k, a in out.items():
        want = ref + (2,) if k == "flow" else ref
        if a.shape != want:
            raise ValueError(f"{which}[{k!r}] must have shape {want}, got {a.shape}")
    return out


def ground_truth_arrays(arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The metrics' `true` dict (TRUE_KEYS) from a sample or batch: each key as it is, or the dataset's
    gt_vehicles_<key> (so a batch of `open_dataset` / torch_adapters samples goes in unchanged)."""
    out = {}
    for k in TRUE_KEYS:
        if k in arrays:
            out[k] = arrays[k]
        elif gt_key("vehicles", k) in arrays:
            out[k] = arrays[gt_key("vehicles", k)]
    return out


def waypoint_inputs(true: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray],
                    only_valid: bool = False) -> WaypointInputs:
    """Checked metric inputs from the `true` (TRUE_KEYS or gt_vehicles_*) and `pred` (PRED_KEYS) dicts of
    [B, K, H, W(, 2)] arrays (K waypoints, the same in both)."""
    t = _as_grids(ground_truth_arrays(true), TRUE_KEYS, "true")
    p = _as_grids(pred, PRED_KEYS, "pred")
    if t["observed_occupancy"].shape != p["observed_occupancy"].shape:
        raise ValueError(
            f"true and pred grids differ: {t['observed_occupancy'].shape} vs {p['observed_occupancy'].shape}"
        )
    return WaypointInputs(
        true_observed=t["observed_occupancy"],
        true_occluded=t["occluded_occupancy"],
        true_flow_origin=t["flow_origin_occupancy"],
        true_flow=t["flow"],
        pred_observed=p["observed_occupancy"],
        pred_occluded=p["occluded_occupancy"],
        pred_flow=p["flow"],
        only_valid=only_valid,
    )
