"""Small named checks of blob header fields: every value a header gives is checked by one of these before it sizes
an allocation, indexes a list or picks a code path (docs/ENCODING.md, "Reading safely"). Each raises BlobError
naming the field; each costs O(the field's own length), so a header is checked in O(its bytes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .blob import BlobError

MAX_NDIM = 8  # no stored array has more axes (the 5-axis flows are the most)


def is_int(v) -> bool:
    """A JSON integer (not a bool, not a float)."""
    return type(v) is int


def count(desc: Mapping, key: str, limit: int, what: str = "field") -> int:
    """desc[key], an integer in [0, limit]."""
    v = desc.get(key)
    if not is_int(v) or not 0 <= v <= limit:
        raise BlobError(f"{what} {key!r} = {_short(v)} is not a count in [0, {limit}]")
    return v


def flag(desc: Mapping, key: str) -> bool:
    """desc[key], true or false (absent: false)."""
    v = desc.get(key, False)
    if type(v) is not bool:
        raise BlobError(f"field {key!r} = {_short(v)} is not true or false")
    return v


def choice(desc: Mapping, key: str, options: Mapping):
    """options[desc[key]] for one of the allowed values."""
    v = desc.get(key)
    if not is_int(v) and not isinstance(v, str) or v not in options:
        raise BlobError(f"field {key!r} = {_short(v)} is not one of {sorted(options)}")
    return options[v]


def index_list(values, bound: int, what: str, length: int | None = None, unique: bool = False,
               nonempty: bool = False) -> list[int]:
    """A list of integers in [0, bound) (of `length` items, each once when `unique`)."""
    if not isinstance(values, list):
        raise BlobError(f"{what} list {_short(values)} is not a list")
    if length is not None and len(values) != length:
        raise BlobError(f"{what} list has {len(values)} items, expected {length}")
    if nonempty and not values:
        raise BlobError(f"{what} list is empty")
    if not all(type(v) is int and 0 <= v < bound for v in values):
        raise BlobError(f"{what} indices {_short(values)} outside [0, {bound})")
    if unique and len(set(values)) != len(values):
        raise BlobError(f"{what} indices {_short(values)} repeat")
    return values


def part_index(desc: Mapping, key: str, nparts: int) -> int:
    """desc[key], the index of one of the blob's parts."""
    v = desc.get(key)
    if not is_int(v) or not 0 <= v < nparts:
        raise BlobError(f"field {key!r} refers to part {_short(v)}; the blob has {nparts}")
    return v


def dtype_of(value, what: str, kinds: str, itemsize: int | None = None) -> np.dtype:
    """The numpy dtype a header names by its `.str` (as the writers record it: '<f4', '|u1', ...), of one of
    `kinds` (numpy kind letters) and of `itemsize` bytes when given. Nothing else is accepted: no structured,
    subarray or object types, no other spelling."""
    if not isinstance(value, str) or len(value) > 32:
        raise BlobError(f"{what} dtype {_short(value)} is not a dtype name")
    try:
        dtype = np.dtype(value)
    except (TypeError, ValueError, SyntaxError):
        raise BlobError(f"{what} dtype {_short(value)} unknown") from None
    if dtype.str != value or dtype.kind not in kinds or (itemsize is not None and dtype.itemsize != itemsize):
        raise BlobError(f"{what} dtype {value!r} is not stored this way")
    return dtype


def shape_of(value, what: str, max_elements: int) -> tuple[int, ...]:
    """A list of at most MAX_NDIM sizes with at most `max_elements` elements in all."""
    if not isinstance(value, list) or len(value) > MAX_NDIM or not all(is_int(n) and n >= 0 for n in value):
        raise BlobError(f"{what} shape {_short(value)} is not a list of at most {MAX_NDIM} sizes")
    if math.prod(value) > max_elements:
        raise BlobError(f"{what} shape {value} is too big (more than {max_elements} elements)")
    return tuple(value)


def check_shape(shape: Sequence[int], expect: Sequence | None, what: str) -> None:
    """BlobError unless `shape` fits `expect`: one int (that size) or range (the sizes allowed) per axis."""
    if expect is None:
        return
    if len(shape) != len(expect) or not all(
        n in e if isinstance(e, range) else n == e for n, e in zip(shape, expect)
    ):
        raise BlobError(f"stored {what} is {list(shape)}, expected {describe_shape(expect)}")


def describe_shape(expect: Sequence) -> str:
    """'[98, 1..768, 1..768]' for an expectation of check_shape."""
    return "[" + ", ".join(f"{e.start}..{e.stop - 1}" if isinstance(e, range) else str(e) for e in expect) + "]"


def largest(expect: Sequence) -> tuple[int, ...]:
    """The largest shape that fits an expectation of check_shape."""
    return tuple(e.stop - 1 if isinstance(e, range) else e for e in expect)


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."
