"""Run mutated blobs through every decoding door and classify what each decode did (the fuzz tests and
benchmarks/hostile_decode.py share this).

A door is one way bytes reach a decoder: the webdataset handler without metadata (the schema's envelope), a
member decoded against a dataset's exact shapes (dense, packed, an input_2d channel selection: what Dataset does),
and the zarr codec against its array's chunk shape (whole and partial). Every decode is timed (CPU) and its peak
traced allocation measured (tracemalloc sees numpy's buffers), and its outcome is one of:

- "ok": it decoded;
- "refused": a BlobError raised by a check (no other exception type in its chain);
- "net": a BlobError that wraps another type (a check missed it; the door's last resort caught it);
- "crash": any other exception.
"""

from __future__ import annotations

import math
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from occflow_data.schema import CHALLENGE
from occflow_data.format.blob import BlobError
from occflow_data.format.budget import ENVELOPE, MAX_OTHER_BYTES, schema_shapes
from occflow_data.format.checks import largest
from occflow_data.format.members import decode_member
from occflow_data.format.read_plan import ReadPlan
from occflow_data.format.wds import OccflowDecoder
from occflow_data.format.zarr_codec import decode_chunk

MEM_FACTOR = 8  # a decode may trace at most this many times the bytes of the array the schema allows ...
MEM_SLACK = 16 << 20  # ... plus this
CPU_LIMIT_S = 2.0  # and take at most this much CPU (a real challenge-grid member: ~1-20 ms)
VOXEL_BYTES = 3 * 4 + 6 * 4  # a voxel as SPEC arrays: int32 coords [3], float32 feats [6]


@dataclass
class Outcome:
    door: str
    member: str
    what: str
    result: str  # ok, refused, net, crash
    error: str
    peak: int  # bytes traced at the peak
    limit: int
    cpu: float

    @property
    def bad(self) -> bool:
        return self.result in ("net", "crash") or self.peak > self.limit or self.cpu > CPU_LIMIT_S


def _exact_shapes() -> dict[str, tuple]:
    from occflow_data.dataset import dataset_metadata

    return schema_shapes(dataset_metadata("webdataset", CHALLENGE, {"gt_classes": ["vehicles"]}))


EXACT = _exact_shapes()
OCCUPANCY = list(range(22))


def _array_bytes(key: str, shape) -> int:
    """Bytes of the largest array `shape` (an expectation) allows for `key`."""
    if shape is None:
        return MAX_OTHER_BYTES
    n = math.prod(largest(shape))
    return n * VOXEL_BYTES if key == "input_3d" else 4 * n


def _zarr_spec(key: str) -> tuple[tuple[int, ...], np.dtype] | None:
    shape = EXACT.get(key)
    if shape is None:
        return None
    return (1, *shape), np.dtype(np.uint8 if key == "input_3d" else np.float32)


def doors() -> dict[str, Callable[[str, bytes], object]]:
    """Door name -> decode(member name, bytes)."""
    handler = OccflowDecoder()

    def zarr(name: str, data: bytes, channels=None):
        key = name.partition(".")[0]
        spec = _zarr_spec(key)
        if spec is None:
            return None
        return decode_chunk(data, spec[0], spec[1], channels if key == "input_2d" else None)

    return {
        "handler": lambda name, data: handler("." + name, data),
        "dense": lambda name, data: decode_member(name, data, ReadPlan(expect=EXACT)),
        "packed": lambda name, data: decode_member(name, data, ReadPlan(packed=True, expect=EXACT)),
        "channels": lambda name, data: decode_member(name, data, ReadPlan(channels=OCCUPANCY, expect=EXACT)),
        "zarr": zarr,
        "zarr_partial": lambda name, data: zarr(name, data, np.arange(22)),
    }


def limit_of(door: str, name: str) -> int:
    key = name.partition(".")[0]
    shape = ENVELOPE.get(key) if door == "handler" else EXACT.get(key, ENVELOPE.get(key))
    if door.startswith("zarr") and key == "input_3d":
        return MEM_FACTOR * math.prod(EXACT["input_3d"]) + MEM_SLACK
    return MEM_FACTOR * _array_bytes(key, shape) + MEM_SLACK


def _classify(e: BaseException) -> str:
    if not isinstance(e, BlobError):
        return "crash"
    cause = e.__cause__
    while cause is not None:
        if not isinstance(cause, BlobError):
            return "net"
        cause = cause.__cause__
    return "refused"


def run_one(door: str, decode: Callable, name: str, data: bytes, what: str = "") -> Outcome:
    """Decode once, measuring CPU and the traced peak (tracemalloc must be running)."""
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.process_time()
    result, error = "ok", ""
    try:
        got = decode(name, data)
        del got
    except Exception as e:  # classified, never hidden: the caller asserts on the result
        result, error = _classify(e), f"{type(e).__name__}: {str(e)[:300]}"
    cpu = time.process_time() - t0
    peak = tracemalloc.get_traced_memory()[1] - base
    return Outcome(door, name, what, result, error, peak, limit_of(door, name), cpu)


def fuzz(blobs: dict[str, bytes], seeds: range, per_blob: int, door_names: list[str] | None = None,
         budget_s: float | None = None) -> list[Outcome]:
    """Mutants of every blob (`per_blob` each, from seeds derived from `seeds`) through every door."""
    from .mutations import Mutator

    all_doors = doors()
    chosen = {k: v for k, v in all_doors.items() if door_names is None or k in door_names}
    out: list[Outcome] = []
    start = time.monotonic()
    started = tracemalloc.is_tracing()
    if not started:
        tracemalloc.start()
    try:
        for seed in seeds:
            for name, blob in sorted(blobs.items()):
                m = Mutator(_seed(seed, name))
                for _ in range(per_blob):
                    mutant, what = m.mutate(blob)
                    for door, decode in chosen.items():
                        out.append(run_one(door, decode, name, mutant, what))
                if budget_s is not None and time.monotonic() - start > budget_s:
                    return out
    finally:
        if not started:
            tracemalloc.stop()
    return out


def _seed(seed: int, name: str) -> int:
    """A seed of (seed, member name) that does not depend on PYTHONHASHSEED."""
    import zlib

    return zlib.crc32(f"{seed}:{name}".encode())
