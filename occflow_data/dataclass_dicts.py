"""Dataclasses from JSON-like dicts with unknown keys refused: the one rule every config file reader follows."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def field_names(cls: type) -> set[str]:
    """The field names of dataclass `cls`."""
    return {f.name for f in dataclasses.fields(cls)}


def check_known_keys(cls: type, d: Mapping[str, Any], what: str, error: type[Exception] = ValueError) -> None:
    """Raise `error` naming the keys of `d` that are no field of `cls` ("unknown <what> keys [...]; valid keys ...")."""
    names = field_names(cls)
    unknown = sorted(set(d) - names)
    if unknown:
        raise error(f"unknown {what} keys {unknown}; valid keys are {sorted(names)}")


def dataclass_from_dict(cls: type[T], d: Mapping[str, Any], what: str, error: type[Exception] = ValueError) -> T:
    """`cls(**d)` after check_known_keys; a missing or mistyped field raises `error` ("bad <what>: ...") too."""
    check_known_keys(cls, d, what, error)
    try:
        return cls(**d)
    except TypeError as e:
        raise error(f"bad {what}: {e}") from None
