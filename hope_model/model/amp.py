"""Mixed precision: the model runs under autocast, its losses in float32 with autocast off.

The usual AMP practice: reductions over a million cells, logs of probabilities and exponentials of log-variances
lose too much in bf16 / fp16, and CUDA autocast refuses some loss ops outright (binary_cross_entropy: "unsafe to
autocast"; CPU autocast runs it, so only an op-level test sees it, tests/hope_model/training/test_amp_ops.py).
`float32_outside_autocast` makes a loss function safe whatever region it is called from.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import TypeVar

import torch

F = TypeVar("F", bound=Callable)


def to_float32(x):
    """`x` with every floating-point tensor in it (also inside dicts, lists and tuples) as float32."""
    if isinstance(x, torch.Tensor):
        return x.float() if x.is_floating_point() else x
    if isinstance(x, dict):
        return {k: to_float32(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(to_float32(v) for v in x)
    return x


def _device_type(x) -> str | None:
    if isinstance(x, torch.Tensor):
        return x.device.type
    values = x.values() if isinstance(x, dict) else x if isinstance(x, (list, tuple)) else ()
    for v in values:
        if (d := _device_type(v)) is not None:
            return d
    return None


def autocast_off(device_type: str | None) -> contextlib.AbstractContextManager:
    """A region with autocast disabled on `device_type` (a no-op for devices autocast does not know)."""
    if device_type is None or not torch.amp.is_autocast_available(device_type):
        return contextlib.nullcontext()
    return torch.autocast(device_type, enabled=False)


def float32_outside_autocast(fn: F) -> F:
    """Decorate a loss: it runs with autocast off, its floating-point tensor arguments cast to float32."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with autocast_off(_device_type((args, kwargs))):
            return fn(*to_float32(args), **to_float32(kwargs))

    return wrapper  # type: ignore[return-value]
