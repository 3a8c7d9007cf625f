"""Read WOMD TFRecord files of either record format into canonical Scenarios, detecting the format per file.

Example:
    for s in iter_scenarios("training.tfrecord-00000-of-01000", on_error=rejects.append):
        ...
"""

from __future__ import annotations

import os
from typing import Callable, Iterator, Literal

from google.protobuf.message import DecodeError

from ..errors import OccflowError, RecordFormatError
from ..scenario.scenario import Scenario, SourceRef
from ..scenario.validate import validate_scenario
from .limits import LIMITS
from .protos import example_pb2
from .scenario_proto import parse_scenario, scenario_from_proto
from .tf_example import scenario_from_example
from .tfrecord import Record, iter_records
from .wire import count_fields, field_bodies

Format = Literal["scenario", "tf_example"]
FORMATS: tuple[Format, ...] = ("scenario", "tf_example")
_SCENARIO_TRACKS, _SCENARIO_LIGHT_STEPS, _SCENARIO_MAP_FEATURES, _SCENARIO_PREDICT = 2, 7, 8, 11


def _looks_like_scenario(data: bytes) -> bool:
    try:
        msg, _ = parse_scenario(data)
    except DecodeError:
        return False
    return bool(msg.scenario_id) and len(msg.tracks) > 0


def _looks_like_example(data: bytes) -> bool:
    try:
        msg = example_pb2.Example.FromString(data)
    except DecodeError:
        return False
    feats = msg.features.feature
    return "scenario/id" in feats or "state/id" in feats


def detect_record_format(data: bytes) -> Format | None:
    """"scenario" (string field 5 and Track field 2), "tf_example" (a features map with WOMD keys) or None.

    A record shaped like a format but holding more parts than the limits (readers/limits.py) is that format
    without being parsed (its conversion then names the limit), so detection costs no more than reading.
    """
    for fmt, looks_like in (("scenario", _looks_like_scenario), ("tf_example", _looks_like_example)):
        if _count_problem(data, fmt) is not None or looks_like(data):
            return fmt
    return None


def detect_format(path: str | os.PathLike) -> Format:
    """The record format of a WOMD TFRecord file, from its first intact record of either format.

    Damaged or foreign records before it are passed over, as `iter_scenarios` does (and reports them).

    Raises:
        RecordFormatError: the file is empty, not a regular file, or no record is of either format.
        CorruptRecordError: the framing is lost before any record of either format.
    """
    problems: list[OccflowError] = []
    for record in iter_records(path, on_corrupt=problems.append):
        fmt = detect_record_format(record.data)
        if fmt is not None:
            return fmt
        problems.append(_neither_format(record, str(path)))
    if problems:
        raise problems[0]
    raise RecordFormatError("empty file: no records", path=str(path), record=0, offset=0)


def _neither_format(record: Record, path: str) -> RecordFormatError:
    return RecordFormatError(
        f"record of {len(record.data)} bytes is neither a WOMD Scenario proto nor a WOMD tf.Example",
        path=path, record=record.index, offset=record.offset,
    )


_EXAMPLE_TOP_LEVEL_FIELDS = 16  # an Example is one `features` message (a few more would be merged parts)


def _count_problem(data: bytes, fmt: Format) -> str | None:
    """Why the record's top level holds more repeated parts than any WOMD record (None if it does not).

    Counted on the wire before parsing, stopping at the first limit passed (readers/limits.py).
    """
    if fmt == "scenario":
        limits = {_SCENARIO_TRACKS: LIMITS.tracks, _SCENARIO_LIGHT_STEPS: LIMITS.steps,
                  _SCENARIO_MAP_FEATURES: LIMITS.map_features, _SCENARIO_PREDICT: LIMITS.tracks}
        _, passed = count_fields(data, limits, LIMITS.top_level_fields)
        return None if passed is None else {
            -1: f"more than {LIMITS.top_level_fields} top-level fields",
            _SCENARIO_TRACKS: f"more than {LIMITS.tracks} tracks",
            _SCENARIO_LIGHT_STEPS: f"more than {LIMITS.steps} dynamic map states (one per step)",
            _SCENARIO_MAP_FEATURES: f"more than {LIMITS.map_features} map features",
            _SCENARIO_PREDICT: f"more than {LIMITS.tracks} tracks_to_predict entries",
        }[passed]
    _, passed = count_fields(data, {}, _EXAMPLE_TOP_LEVEL_FIELDS)
    if passed is not None:
        return f"more than {_EXAMPLE_TOP_LEVEL_FIELDS} top-level fields in a tf.Example"
    for body in (field_bodies(data, frozenset({1})) or {1: []})[1]:  # Example.features: Features{feature map}
        _, passed = count_fields(body, {}, LIMITS.example_features)
        if passed is not None:
            return f"more than {LIMITS.example_features} features"
    return None


def _check_counts(data: bytes, fmt: Format) -> None:
    problem = _count_problem(data, fmt)
    if problem is not None:
        raise RecordFormatError(
            f"{problem} in a record of {len(data)} bytes (far beyond any WOMD record; refused unparsed)")


def scenario_from_record(record: Record, path: str, fmt: Format) -> Scenario:
    """Parse and convert one record of a file of format `fmt`.

    Any malformed record ends here as a RecordFormatError with a reason, never as another exception: the counts
    are checked before parsing (readers/limits.py), and a converter that trips over a record it did not foresee
    is reported the same way, naming what it raised.

    Raises:
        RecordFormatError: it does not parse as `fmt` or its parts are inconsistent (naming file, record, offset).
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; expected one of {FORMATS}")
    source = SourceRef(path=path, record=record.index, offset=record.offset, format=fmt)
    try:
        if len(record.data) > LIMITS.record_bytes:
            raise RecordFormatError(f"record of {len(record.data)} bytes is over the limit of {LIMITS.record_bytes}")
        _check_counts(record.data, fmt)
        if fmt == "scenario":
            msg, raw = parse_scenario(record.data)
            return scenario_from_proto(msg, source, raw=raw)
        return scenario_from_example(example_pb2.Example.FromString(record.data), source)
    except DecodeError as e:
        raise RecordFormatError(f"cannot parse as a {fmt} record: {e}", path, record.index, record.offset) from e
    except OccflowError as e:
        raise type(e)(e.reason, path, record.index, record.offset) from e
    except MemoryError:
        raise RecordFormatError(f"converting this {len(record.data)}-byte {fmt} record ran out of memory",
                                path, record.index, record.offset) from None
    except (ArithmeticError, IndexError, KeyError, TypeError, ValueError) as e:
        raise RecordFormatError(f"malformed {fmt} record: converting it raised {type(e).__name__}: {e}",
                                path, record.index, record.offset) from e


def iter_scenarios(
    path: str | os.PathLike,
    on_error: Callable[[OccflowError], None] | None = None,
    validate: bool = True,
    fmt: Format | None = None,
) -> Iterator[Scenario]:
    """Stream the scenarios of one WOMD TFRecord file, format detected from its first intact record.

    Args:
        path: a Scenario or tf.Example TFRecord file.
        on_error: None to raise on the first bad record; otherwise called with each error (a corrupt frame,
            an unparseable record, a scenario failing `validate_scenario`) while iteration goes on with the
            next record (a frame whose length is damaged ends the file). A bad first record is no different:
            the format comes from the first record that is of either format, the ones before it are reported.
        validate: run `validate_scenario` on each scenario (errors go the same way as parse errors).
        fmt: skip detection and read the file as this format.

    Yields:
        Scenarios with `.source = SourceRef(path, record, offset, format)`.
    """
    path = str(path)
    if fmt is not None and fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; expected one of {FORMATS}")

    def report(err: OccflowError) -> None:
        if on_error is None:
            raise err
        on_error(err)

    records = iter_records(path, on_corrupt=on_error)
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except OccflowError as e:  # the file as a whole (not a regular file, empty, gzip), or a frame when raising
            report(e)
            return
        try:
            if fmt is None:
                fmt = detect_record_format(record.data)
                if fmt is None:
                    raise _neither_format(record, path)
            scenario = scenario_from_record(record, path, fmt)
            if validate:
                validate_scenario(scenario)
        except OccflowError as e:
            report(e)
            continue
        yield scenario


def file_has_future(path: str | os.PathLike) -> bool | None:
    """Whether the scenes of a WOMD file have a future: False for the test split's layout
    (11 steps, or a tf.Example whose future is all invalid), judged from the first record that converts and
    validates; None if none does."""
    from ..scenario.steps import HISTORY_ONLY_STEPS

    try:  # the first record of either format that converts, as detect_format and iter_scenarios see the file
        for record in iter_records(path, on_corrupt=lambda err: None):
            fmt = detect_record_format(record.data)
            if fmt is None:
                continue
            try:
                scenario = scenario_from_record(record, str(path), fmt)
                validate_scenario(scenario)  # a record the job rejects says nothing about the file's kind
            except OccflowError:
                continue
            return scenario.num_steps > HISTORY_ONLY_STEPS
    except OccflowError:
        return None
    return None


def read_scenarios(path: str | os.PathLike, validate: bool = True) -> list[Scenario]:
    """All scenarios of a file (raising on the first bad record)."""
    return list(iter_scenarios(path, validate=validate))
