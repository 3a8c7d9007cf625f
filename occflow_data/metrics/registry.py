"""Name -> per-waypoint metric registry (waymax `metric_factory` style): duplicates and unknown names raise.

The seven SPEC §4 metrics are built in (computed together in one pass by `waypoint_scores.builtin_metrics`);
`register_metric` adds others, each a function of the checked `WaypointInputs` of a batch.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

from .inputs import WaypointInputs
from .result import METRIC_NAMES, MetricResult
from .waypoint_scores import builtin_metrics

MetricFn = Callable[[WaypointInputs], MetricResult]

_REGISTERED: dict[str, MetricFn] = {}


def register_metric(name: str) -> Callable[[MetricFn], MetricFn]:
    """Decorator adding `fn` to the registry under `name`; raises ValueError if the name is taken."""

    def add(fn: MetricFn) -> MetricFn:
        if name in METRIC_NAMES:
            raise ValueError(f"metric {name!r} is already registered (built in)")
        if name in _REGISTERED:
            raise ValueError(f"metric {name!r} is already registered (by {_REGISTERED[name].__qualname__})")
        _REGISTERED[name] = fn
        return fn

    return add


def get_metric(name: str) -> MetricFn:
    """The metric registered as `name`; raises ValueError naming the known metrics."""
    if name in METRIC_NAMES:  # all seven are one pass: compute_waypoint_metrics runs it once for any of them
        return functools.partial(_builtin, name)
    try:
        return _REGISTERED[name]
    except KeyError:
        raise ValueError(f"unknown metric {name!r}; registered: {list(metric_names())}") from None


def _builtin(name: str, x: WaypointInputs) -> MetricResult:
    """Built-in metric `name` of a batch."""
    return builtin_metrics(x)[name]


def metric_names() -> tuple[str, ...]:
    """Every metric name: the built-in ones in SPEC order, then the registered ones in registration order."""
    return METRIC_NAMES + tuple(_REGISTERED)
