"""Bulk decoding of repeated proto messages of fixed-width fields with numpy: the Scenario reader's hot path.

Protobuf's Python objects cost a few hundred nanoseconds per field access; a WOMD scenario has ~7,500 object
states and ~20,000 map points. Their serialized bytes have a simple shape (tags in field-number order,
fixed-width values), so they are decoded here in bulk from `SerializeToString()` of their parents. Anything
unexpected (an unknown field, another field order, a multi-byte bool) makes these functions return None so the
caller falls back to the message objects: the result is the same either way, only slower.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

WIRE_VARINT, WIRE_FIXED64, WIRE_LEN, WIRE_FIXED32 = 0, 1, 2, 5
_WIDTH = {"<f8": (WIRE_FIXED64, 8), "<f4": (WIRE_FIXED32, 4), "bool": (WIRE_VARINT, 1)}


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = buf[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, pos
        shift += 7


class Malformed(ValueError):
    """The bytes are not a serialized message (a field runs past the end, or an unknown wire type)."""


def iter_fields(buf: bytes | memoryview) -> Iterator[tuple[int, int, int, int, int]]:
    """(field number, wire type, field start, value start, field end) of each top-level field of a serialized message.

    The value of a length-delimited field starts after its length; the one walker of the wire format that the
    functions below share. Raises Malformed (also for a truncated last field) once the bytes stop making sense.
    """
    pos, end = 0, len(buf)
    try:
        while pos < end:
            start, key = pos, buf[pos]  # (one-byte keys and lengths, the common case, skip the varint call)
            key, pos = (key, pos + 1) if key < 0x80 else _varint(buf, pos)
            wire = key & 7
            if wire == WIRE_LEN:
                n = buf[pos]
                n, pos = (n, pos + 1) if n < 0x80 else _varint(buf, pos)
                value, pos = pos, pos + n
            elif wire == WIRE_VARINT:
                value = pos
                _, pos = _varint(buf, pos)
            elif wire == WIRE_FIXED64:
                value, pos = pos, pos + 8
            elif wire == WIRE_FIXED32:
                value, pos = pos, pos + 4
            else:
                raise Malformed(f"wire type {wire} at byte {start}")
            if pos > end:
                raise Malformed(f"field {key >> 3} at byte {start} runs past the end")
            yield key >> 3, wire, start, value, pos
    except IndexError:
        raise Malformed("a varint runs past the end") from None


def skip_fields_below(buf: bytes, field_number: int) -> int | None:
    """Byte position of the first field numbered >= `field_number` (len(buf) if none); None if malformed."""
    try:
        for number, _, start, _, _ in iter_fields(buf):
            if number >= field_number:
                return start
    except Malformed:
        return None
    return len(buf)


def drop_fields(buf: bytes, keep: frozenset[int]) -> bytes | None:
    """`buf` without its top-level fields whose numbers are not in `keep`; None if malformed.

    Dropped fields are stepped over by their length, never decoded (WOMD's lidar and camera fields 12, 13 of a
    Scenario are megabytes); the result is `buf` itself when nothing is dropped, else one copy of what is kept.
    """
    view = memoryview(buf)
    kept: list[memoryview] = []
    run = 0  # [run, start) is the current run of kept fields
    try:
        for number, _, start, _, end in iter_fields(view):
            if number not in keep:
                if start > run:
                    kept.append(view[run:start])
                run = end
    except Malformed:
        return None
    if run == 0:
        return buf
    kept.append(view[run:])
    return b"".join(kept)


def count_fields(
    buf: bytes | memoryview, limits: Mapping[int, int], max_fields: int
) -> tuple[dict[int, int], int | None]:
    """Count the top-level fields of one serialized message by number, stopping as soon as a count passes its limit.

    Costs one step per field up to the first limit passed, so a crafted message of millions of tiny fields is
    refused before a parser allocates anything for it.

    Returns:
        (counts of the field numbers in `limits`, the number whose limit was passed, or -1 when more than
        `max_fields` fields of any number came first, or None). A malformed buffer just ends the count: the parser
        that follows names that fault.
    """
    counts = {n: 0 for n in limits}
    try:
        for seen, (number, *_) in enumerate(iter_fields(memoryview(buf)), 1):
            if seen > max_fields:
                return counts, -1
            if number in counts:
                counts[number] += 1
                if counts[number] > limits[number]:
                    return counts, number
    except Malformed:
        pass
    return counts, None


def field_bodies(buf: bytes | memoryview, numbers: frozenset[int]) -> dict[int, list[memoryview]] | None:
    """Bodies of the length-delimited fields numbered in `numbers` of one message, in order; None if malformed."""
    view = memoryview(buf)
    out: dict[int, list[memoryview]] = {n: [] for n in numbers}
    try:
        for number, wire, _, value, end in iter_fields(view):
            if wire == WIRE_LEN and number in out:
                out[number].append(view[value:end])
    except Malformed:
        return None
    return out


def split_submessages(buf: bytes, field_number: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Body [start, end) of every length-delimited field in `buf`, which must hold only field `field_number`.

    Submessages shorter than 128 bytes (one-byte length) are split without a Python loop: every byte equal to
    the tag is a candidate frame start pointing at the next one, and the chain from byte 0 is followed by
    pointer doubling (log2(count) numpy gathers). Longer submessages take the plain loop.
    """
    tag = (field_number << 3) | WIRE_LEN
    u8 = np.frombuffer(buf, dtype=np.uint8)
    n = len(u8)
    if n < 2 or u8[0] != tag:
        return None
    cand = np.flatnonzero(u8[:-1] == tag)
    lens = u8[cand + 1].astype(np.int64)
    nxt = cand + 2 + lens
    m = len(cand)
    end_node, dead_node = m, m + 1
    idx = np.minimum(np.searchsorted(cand, nxt), m - 1)
    jump = np.where((cand[idx] == nxt) & (lens < 0x80), idx, np.where(nxt == n, end_node, dead_node))
    jump[lens >= 0x80] = dead_node
    jump = np.r_[jump, end_node, dead_node]
    chain = np.zeros(1, dtype=np.int64)
    while chain[-1] < m:
        chain = np.r_[chain, jump[chain]]  # chain[k + len] = next^len(chain[k])
        jump = jump[jump]
    stop = int(np.argmax(chain >= m))
    if chain[stop] != end_node:
        return _split_loop(buf, tag)  # a long submessage or a malformed buffer
    starts = cand[chain[:stop]] + 2
    return starts, starts + lens[chain[:stop]]


def _split_loop(buf: bytes, tag: int) -> tuple[np.ndarray, np.ndarray] | None:
    starts, lengths = [], []
    pos, n = 0, len(buf)
    try:
        while pos < n:
            if buf[pos] != tag:
                return None
            length, pos = _varint(buf, pos + 1)
            starts.append(pos)
            lengths.append(length)
            pos += length
    except IndexError:
        return None
    if pos != n:
        return None
    starts_arr = np.array(starts, dtype=np.int64)
    return starts_arr, starts_arr + np.array(lengths, dtype=np.int64)


def decode_fixed_fields(
    buf: bytes, starts: np.ndarray, ends: np.ndarray, fields: list[tuple[str, int, str]]
) -> dict[str, np.ndarray] | None:
    """Decode messages buf[starts[i]:ends[i]] holding any subset of `fields`, in the given (field-number) order.

    Args:
        fields: (name, field number, "<f8" | "<f4" | "bool") in serialized order.

    Returns:
        name -> values [M] (float64, float32 or bool; 0 where the field is absent), or None if any message holds
        something else.
    """
    u8 = np.frombuffer(buf, dtype=np.uint8)
    last = len(u8) - 1
    cur = starts.copy()
    out = {}
    for name, number, kind in fields:
        wire, width = _WIDTH[kind]
        has = (cur < ends) & (u8[np.minimum(cur, last)] == ((number << 3) | wire))
        pos = cur[has]
        if pos.size and pos.max() + width > last:
            return None
        raw = u8[pos[:, None] + 1 + np.arange(width)]  # [k, width] bytes of the values
        if kind == "bool":
            if np.any(raw > 1):
                return None
            values = np.zeros(len(starts), dtype=np.bool_)
            values[has] = raw[:, 0] == 1
        else:
            values = np.zeros(len(starts), dtype=np.dtype(kind).newbyteorder("="))
            values[has] = raw.view(kind)[:, 0]
        out[name] = values
        cur = cur + has * (1 + width)
    if np.any(cur != ends):
        return None
    return out


_POINT = np.dtype([("tag", "u1"), ("len", "u1"), ("tx", "u1"), ("x", "<f8"), ("ty", "u1"), ("y", "<f8"),
                   ("tz", "u1"), ("z", "<f8")])
POINT_BYTES = _POINT.itemsize


def decode_points(buf: bytes, field_numbers: np.ndarray) -> np.ndarray | None:
    """float64 [P, 3] from P consecutive MapPoint fields (x, y, z all set) filling `buf`; point i must be field
    `field_numbers[i]` (< 16) of its parent. None if the bytes are anything else."""
    count = len(field_numbers)
    if len(buf) != count * POINT_BYTES:
        return None
    recs = np.frombuffer(buf, dtype=_POINT, count=count)
    tags = (np.asarray(field_numbers) << 3) | WIRE_LEN
    expected = (("len", 27), ("tx", 0x09), ("ty", 0x11), ("tz", 0x19))
    if not np.all(recs["tag"] == tags) or not all(np.all(recs[k] == v) for k, v in expected):
        return None
    return np.stack([recs["x"], recs["y"], recs["z"]], axis=-1).astype(np.float64)
