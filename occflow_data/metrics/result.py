"""What a metric gives (MetricResult) and the names of the seven built-in SPEC §4 metrics: the bottom of the metrics
package, importing none of it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METRIC_NAMES = (
    "vehicles_observed_auc",
    "vehicles_observed_iou",
    "vehicles_occluded_auc",
    "vehicles_occluded_iou",
    "vehicles_flow_epe",
    "vehicles_flow_warped_occupancy_auc",
    "vehicles_flow_warped_occupancy_iou",
)


@dataclass(frozen=True)
class MetricResult:
    """One metric at every waypoint of every scenario.

    Attributes:
      value: float32 [B, K], the metric per scenario and waypoint (0 where not valid).
      valid: bool [B, K], False where SPEC §4's skip rule leaves the waypoint out.
    """

    value: np.ndarray
    valid: np.ndarray

    def per_scenario(self) -> np.ndarray:
        """float64 [B]: mean over the valid waypoints (float32 sum as the official `_mean`), 0 where none is."""
        count = self.valid.sum(axis=-1)
        total = np.where(self.valid, self.value, np.float32(0.0)).astype(np.float32).sum(axis=-1, dtype=np.float32)
        return np.where(count > 0, total.astype(np.float64) / np.maximum(count, 1), 0.0)
