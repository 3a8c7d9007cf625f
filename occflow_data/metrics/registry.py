"""Name -> per-waypoint metric registry (waymax `metric_factory` style): duplicates and unknown names raise."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .occupancy_flow import WaypointInputs


@dataclass(frozen=True)
class MetricResult:
    """One metric at every waypoint of every scenario.

    Attributes:
      value: float32 [B, 8], the metric per scenario and waypoint (0 where not valid).
      valid: bool [B, 8], False where SPEC §4's skip rule leaves the waypoint out.
    """

    value: np.ndarray
    valid: np.ndarray

    def per_scenario(self) -> np.ndarray:
        """float64 [B]: mean over the valid waypoints (float32 sum as the official `_mean`), 0 where none is."""
        count = self.valid.sum(axis=-1)
        total = np.where(self.valid, self.value, np.float32(0.0)).astype(np.float32).sum(axis=-1, dtype=np.float32)
        return np.where(count > 0, total.astype(np.float64) / np.maximum(count, 1), 0.0)


MetricFn = Callable[["WaypointInputs"], MetricResult]

_METRICS: dict[str, MetricFn] = {}


def register_metric(name: str) -> Callable[[MetricFn], MetricFn]:
    """Decorator adding `fn` to the registry under `name`; raises ValueError if the name is taken."""

    def add(fn: MetricFn) -> MetricFn:
        if name in _METRICS:
            raise ValueError(f"metric {name!r} is already registered (by {_METRICS[name].__qualname__})")
        _METRICS[name] = fn
        return fn

    return add


def get_metric(name: str) -> MetricFn:
    """The metric registered as `name`; raises ValueError naming the known metrics."""
    try:
        return _METRICS[name]
    except KeyError:
        raise ValueError(f"unknown metric {name!r}; registered: {list(_METRICS)}") from None


def metric_names() -> tuple[str, ...]:
    """Every registered metric name, in registration order."""
    return tuple(_METRICS)
