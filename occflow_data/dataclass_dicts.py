"""Dataclasses from JSON-like dicts with unknown keys refused and every value checked against its field's declared
type and range: the one rule every config file reader follows."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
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


# -- values: the declared type of every field, finite numbers, and stated ranges ------------------------------------


def _show(value: Any) -> str:
    """`value` as a config file spells it (JSON: "2", Infinity, null, true), at most 60 characters."""
    try:
        text = json.dumps(value, default=repr)
    except (TypeError, ValueError, RecursionError):
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _describe(tp: Any) -> str:
    """A declared type in words: "an integer", "a list of integers", "a string or null"."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if tp is type(None):
        return "null"
    if origin in (tuple, list):
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"a list of {len(args)} {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        item = _describe(args[0]).removeprefix("a ").removeprefix("an ") if args else "value"
        return f"a list of {item}s"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string", dict: "an object"}
    if tp in names or origin is dict:
        return names[dict if origin is dict else tp]
    return f"a {getattr(tp, '__name__', tp)}"


def _type_problem(value: Any, tp: Any) -> str | None:
    """Why `value` is not of declared type `tp` (None when it is); ints pass as floats, lists as tuples, bools
    never as numbers, non-finite floats never."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        problems = [_type_problem(value, a) for a in args]
        if any(p is None for p in problems):
            return None
        # the arm of the value's own kind says best what is wrong (a list holding a string, a float not finite)
        near = [p for p, a in zip(problems, args) if "finite" in p or (
            isinstance(value, (tuple, list)) and typing.get_origin(a) in (tuple, list))]
        return near[0] if near else f"is not {_describe(tp)}"
    if tp is Any:
        return None
    if tp is type(None):
        return None if value is None else "is not null"
    if tp is bool:
        return None if isinstance(value, bool) else "is not true or false"
    if tp is int:
        return None if isinstance(value, int) and not isinstance(value, bool) else "is not an integer"
    if tp is float:
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return "is not a number"
        return None if math.isfinite(value) else "is not a finite number"
    if tp is str:
        return None if isinstance(value, str) else "is not a string"
    if origin in (tuple, list):
        if not isinstance(value, (tuple, list)):
            return f"is not {_describe(tp)}"
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                return f"is not {_describe(tp)}"
            items = list(zip(value, args))
        else:
            items = [(v, args[0] if args else Any) for v in value]
        for v, a in items:
            if (p := _type_problem(v, a)) is not None:
                return f"holds {_show(v)}, which {p}"
        return None
    if tp is dict or origin is dict:
        return None if isinstance(value, dict) else "is not an object"
    if isinstance(tp, type):
        return None if isinstance(value, tp) else f"is not {_describe(tp)}"
    return None


@dataclasses.dataclass(frozen=True)
class Range:
    """Bounds of a number (or of each number of a list): lo <= x <= hi, or lo < x with `lo_open` (None: unbounded)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def problem(self, x: float) -> str | None:
        """Why `x` is outside (None when inside)."""
        below = self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo)
        above = self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi)
        return f"is outside {self}" if below or above else None

    def __str__(self) -> str:
        lo = "" if self.lo is None else f"{_num(self.lo)} {'<' if self.lo_open else '<='} "
        hi = "" if self.hi is None else f" {'<' if self.hi_open else '<='} {_num(self.hi)}"
        return f"{lo}x{hi}"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def check_values(obj: Any, what: str, ranges: Mapping[str, Range] | None = None,
                 error: type[Exception] = ValueError) -> None:
    """Raise `error` for the first field of dataclass `obj` whose value is not of its declared type (see
    _type_problem) or is outside `ranges[name]`: one line naming the key and the value, e.g.
    "config optim.lr: Infinity is not a finite number". `what` prefixes the field name ("config optim.")."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        problem = _type_problem(value, hints.get(f.name, Any))
        limit = (ranges or {}).get(f.name)
        if problem is None and limit is not None and value is not None:
            numbers = value if isinstance(value, (tuple, list)) else [value]
            bad = next((v for v in numbers if isinstance(v, (int, float)) and limit.problem(v)), None)
            if bad is not None:
                problem = limit.problem(bad) if bad is value else f"holds {_show(bad)}, which {limit.problem(bad)}"
        if problem is not None:
            raise error(f"{what}{f.name}: {_show(value)} {problem}")
