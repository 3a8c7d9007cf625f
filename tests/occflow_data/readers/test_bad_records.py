"""Hostile and broken records, built from the real WOMD records and synthetic ones: a bad first record loses nothing
else, every crafted record is rejected with a reason (never another exception), parsing cost is bounded."""

from __future__ import annotations

import os
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from occflow_data.errors import CorruptRecordError, OccflowError, RecordFormatError, ScenarioValidationError
from occflow_data.raster.sample import rasterize_sample
from occflow_data.readers import detect_format, iter_records, iter_scenarios
from occflow_data.readers.limits import LIMITS
from occflow_data.readers.protos import example_pb2, scenario_pb2
from occflow_data.readers.scenario_proto import scenario_to_proto
from occflow_data.readers.tf_example import scenario_to_example
from occflow_data.readers.tfrecord import Record, TFRecordWriter
from occflow_data.readers.womd import scenario_from_record
from occflow_data.scenario.validate import validate_scenario
from occflow_data.schema import get_grid
from occflow_data.synth import generate_scenarios


def _write(path: Path, payloads: list[bytes]) -> Path:
    with TFRecordWriter(path) as w:
        for p in payloads:
            w.write(p)
    return path


def _ld(field: int, body: bytes) -> bytes:
    """A length-delimited field on the wire."""
    key, n, out = (field << 3) | 2, len(body), bytearray()
    out.append(key) if key < 0x80 else out.extend([key & 0x7F | 0x80, key >> 7])
    while True:
        out.append(n & 0x7F | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out) + body


@pytest.fixture(scope="module")
def real(scenario_file: Path, example_file: Path) -> dict[str, bytes]:
    """The real records of both formats."""
    return {"scenario": next(iter_records(scenario_file)).data, "tf_example": next(iter_records(example_file)).data}


@pytest.fixture(scope="module")
def synth() -> dict[str, list[bytes]]:
    """Two synthetic scenes in both formats (`occflow-data synth` writes these records)."""
    scenes = generate_scenarios(2, seed=31)
    return {"scenario": [scenario_to_proto(s).SerializeToString() for s in scenes],
            "tf_example": [scenario_to_example(s).SerializeToString() for s in scenes]}


def _read(path: Path) -> tuple[list[int], list[OccflowError]]:
    errors: list[OccflowError] = []
    return [s.source.record for s in iter_scenarios(path, on_error=errors.append)], errors


# --------------------------------------------------------------------------------------------------------------------
# A bad first record


@pytest.mark.parametrize("fmt", ["scenario", "tf_example"])
@pytest.mark.parametrize("damage", ["checksum", "garbage", "too_large"])
def test_a_bad_first_record_loses_nothing_else(fmt: str, damage: str, real, synth, tmp_path: Path):
    first = b"\xff\xfe not a protocol buffer \x00" * 8 if damage == "garbage" else synth[fmt][0]
    path = _write(tmp_path / "f.tfrecord", [first, real[fmt], synth[fmt][1]])
    if damage == "checksum":
        raw = bytearray(path.read_bytes())
        raw[12 + len(first) // 2] ^= 0x40
        path.write_bytes(bytes(raw))
    if damage == "too_large":  # a frame whose (intact) length field is over the limit: skipped unread
        raw = path.read_bytes()
        length = LIMITS.record_bytes + 1
        header = struct.pack("<Q", length)
        from occflow_data.readers.tfrecord import masked_crc32c

        big = header + struct.pack("<I", masked_crc32c(header)) + b"\x00" * length + b"\x00\x00\x00\x00"
        path.write_bytes(big + raw[16 + len(first):])
    assert detect_format(path) == fmt
    got, errors = _read(path)
    assert got == [1, 2]
    (err,) = errors
    assert (err.path, err.record, err.offset) == (str(path), 0, 0)
    expected = {"checksum": (CorruptRecordError, "data checksum mismatch"),
                "garbage": (RecordFormatError, "neither a WOMD Scenario proto nor a WOMD tf.Example"),
                "too_large": (RecordFormatError, f"over the limit of {LIMITS.record_bytes} bytes")}[damage]
    assert type(err) is expected[0] and expected[1] in err.reason


def test_a_file_of_only_bad_records_names_the_first(tmp_path: Path):
    path = _write(tmp_path / "junk.tfrecord", [b"\x08\x01", b"\x10\x02"])
    with pytest.raises(RecordFormatError, match="neither a WOMD Scenario proto") as e:
        detect_format(path)
    assert e.value.record == 0
    got, errors = _read(path)
    assert got == [] and [x.record for x in errors] == [0, 1]


@pytest.mark.timeout(30)
def test_a_fifo_fails_at_once_instead_of_blocking(tmp_path: Path):
    fifo = tmp_path / "pipe.tfrecord"
    os.mkfifo(fifo)
    with pytest.raises(RecordFormatError, match=r"not a regular file \(a FIFO\)"):
        list(iter_records(fifo))
    got, errors = _read(fifo)
    assert got == [] and "a FIFO" in errors[0].reason and errors[0].path == str(fifo)


# --------------------------------------------------------------------------------------------------------------------
# Crafted tf.Examples and Scenarios: a reason, never another exception


def _example(data: bytes) -> example_pb2.Example:
    return example_pb2.Example.FromString(data)


def _set_floats(ex, key: str, values) -> None:
    f = ex.features.feature[key]
    f.ClearField("kind") if f.WhichOneof("kind") else None
    f.float_list.value.extend(values)


def _all_roadgraph_invalid(ex):
    v = ex.features.feature["roadgraph_samples/valid"].int64_list.value
    v[:] = [0] * len(v)


def _empty_states(ex):
    for key in list(ex.features.feature):
        if key.startswith("state/"):
            kind = ex.features.feature[key].WhichOneof("kind")
            del getattr(ex.features.feature[key], kind).value[:]


def _nan_valid_flags(ex):
    n = len(ex.features.feature["state/past/valid"].int64_list.value)
    _set_floats(ex, "state/past/valid", [float("nan")] * n)


def _int_coordinates(ex):
    f = ex.features.feature["state/current/x"]
    values = [int(v) for v in f.float_list.value]
    f.ClearField("float_list")
    f.int64_list.value.extend(values)


def _huge_box(ex):
    valid = ex.features.feature["state/current/valid"].int64_list.value
    length = ex.features.feature["state/current/length"].float_list.value
    length[list(valid).index(1)] = 1e30


def _nan_ids(ex):
    ids = ex.features.feature["state/id"].float_list.value
    ids[0] = float("nan")


def _binary_id(ex):
    ex.features.feature["scenario/id"].bytes_list.value[0] = b"\xff\xfe\x00id"


def _path_id(ex):
    ex.features.feature["scenario/id"].bytes_list.value[0] = b"../../etc/x"


def _control_char_id(ex):
    ex.features.feature["scenario/id"].bytes_list.value[0] = b"a\nb"


def _short_xyz(ex):
    del ex.features.feature["roadgraph_samples/xyz"].float_list.value[-1]


CRAFTED = {  # name -> (mutation, error type or None when the scene is fine, reason fragment)
    "all roadgraph samples invalid": (_all_roadgraph_invalid, None, ""),
    "empty state lists": (_empty_states, ScenarioValidationError, "no agents: the scenario has no tracks"),
    "NaN where the valid flags belong": (_nan_valid_flags, RecordFormatError,
                                         "'state/past/valid' is a float_list, expected a int64_list"),
    "ints where coordinates belong": (_int_coordinates, RecordFormatError,
                                      "'state/current/x' is a int64_list, expected a float_list"),
    "a 1e30 m box": (_huge_box, ScenarioValidationError, "implausible (outside [0, 100]) length in a valid state"),
    "NaN track id": (_nan_ids, RecordFormatError, "'state/id' holds non-finite values"),
    "a scenario id that is not UTF-8": (_binary_id, RecordFormatError, "'scenario/id' b'\\xff\\xfe\\x00id' is not UTF-8"),
    "a path as scenario id": (_path_id, None, ""),
    "a control character in the id": (_control_char_id, ScenarioValidationError, "holds the control or unassigned"),
    "roadgraph sizes disagree": (_short_xyz, RecordFormatError, "roadgraph_samples sizes disagree"),
}


@pytest.mark.parametrize("case", list(CRAFTED))
def test_crafted_tf_examples_are_rejected_with_a_reason(case: str, real, tmp_path: Path):
    mutate, error, reason = CRAFTED[case]
    ex = _example(real["tf_example"])
    mutate(ex)
    path = _write(tmp_path / "crafted.tfrecord", [ex.SerializeToString(), real["tf_example"]])
    got, errors = _read(path)
    if error is None:
        assert got == [0, 1] and errors == []
        return
    assert got == [1]
    (err,) = errors
    assert type(err) is error and (err.path, err.record, err.offset) == (str(path), 0, 0)
    assert reason in err.reason, err.reason


def test_all_invalid_roadgraph_is_a_scene_without_a_map(real):
    ex = _example(real["tf_example"])
    _all_roadgraph_invalid(ex)
    s = scenario_from_record(Record(0, 0, ex.SerializeToString()), "x", "tf_example")
    assert s.map.num_elements == 0 and s.map.num_points == 0
    assert s.tracks.num_objects > 0


def _mutate_example(rng: np.random.Generator, ex: example_pb2.Example) -> None:
    keys = sorted(ex.features.feature)
    key = keys[rng.integers(len(keys))]
    f = ex.features.feature[key]
    kind = f.WhichOneof("kind")
    values = list(getattr(f, kind).value) if kind else []
    op = rng.integers(7)
    if op == 0:
        del ex.features.feature[key]
    elif op == 1:
        f.ClearField(kind)
    elif op == 2 and kind != "bytes_list":  # the other number kind, same values
        f.ClearField(kind)
        if kind == "float_list":
            f.int64_list.value.extend(int(v) if np.isfinite(v) else 0 for v in values)
        else:
            f.float_list.value.extend(float(v) for v in values)
    elif op == 3 and values:
        del getattr(f, kind).value[len(values) // 2:]
    elif op == 4 and kind == "float_list":
        special = rng.choice([np.nan, np.inf, -np.inf, 1e30, -1e30, 0.0])
        getattr(f, kind).value[:] = [float(special)] * len(values)
    elif op == 5 and kind == "int64_list":
        getattr(f, kind).value[:] = [int(rng.choice([-(2 ** 63), 2 ** 63 - 1, -1, 0, 10 ** 6]))] * len(values)
    elif op == 6:
        f.ClearField(kind) if kind else None
        f.bytes_list.value.append(b"\x00\xff")


def _mutate_scenario(rng: np.random.Generator, msg: scenario_pb2.Scenario) -> None:
    op = rng.integers(11)
    if op == 0:
        del msg.timestamps_seconds[rng.integers(len(msg.timestamps_seconds)):]
    elif op == 1:
        msg.sdc_track_index = int(rng.choice([-5, len(msg.tracks), 2 ** 31 - 1]))
    elif op == 2:
        tr = msg.tracks[rng.integers(len(msg.tracks))]
        del tr.states[rng.integers(len(tr.states)):]
    elif op == 3:
        msg.current_time_index = int(rng.choice([-1, 91, 2 ** 31 - 1]))
    elif op == 4:
        tr = msg.tracks[rng.integers(len(msg.tracks))]
        st = tr.states[rng.integers(len(tr.states))]
        setattr(st, str(rng.choice(["center_x", "length", "heading", "velocity_x"])),
                float(rng.choice([np.nan, np.inf, 1e30, -1e300])))
        st.valid = True
    elif op == 5:
        msg.tracks_to_predict.add(track_index=int(rng.choice([-1, 10 ** 6])))
    elif op == 6:
        del msg.dynamic_map_states[rng.integers(len(msg.dynamic_map_states)):]
    elif op == 7:
        feature = msg.map_features[rng.integers(len(msg.map_features))]
        feature.lane.polyline.add(x=float(rng.choice([np.nan, 1e30])), y=0.0, z=0.0)
    elif op == 8:  # the ones below leave a scene that should still rasterize
        del msg.dynamic_map_states[:]
    elif op == 9:
        msg.objects_of_interest.extend(rng.integers(-(2 ** 31), 2 ** 31 - 1, 3).tolist())
    elif op == 10:
        del msg.map_features[rng.integers(len(msg.map_features))]


@pytest.mark.parametrize("fmt", ["scenario", "tf_example"])
def test_fuzzed_records_give_a_scenario_or_a_reason(fmt: str, real):
    """Random damage to the real record: converting and validating raise nothing but OccflowError, and whatever
    passes validation rasterizes."""
    rng = np.random.default_rng(14)
    grid = get_grid("challenge")
    outcomes = {"ok": 0, "rejected": 0}
    for _ in range(40):
        if fmt == "tf_example":
            msg = _example(real[fmt])
            for _ in range(rng.integers(1, 4)):
                _mutate_example(rng, msg)
        else:
            msg = scenario_pb2.Scenario.FromString(real[fmt])
            for _ in range(rng.integers(1, 3)):
                _mutate_scenario(rng, msg)
        try:
            s = scenario_from_record(Record(0, 0, msg.SerializeToString()), "fuzz", fmt)
            validate_scenario(s)
        except OccflowError as e:
            assert "\n" not in str(e)
            outcomes["rejected"] += 1
            continue
        rasterize_sample(s, grid)
        outcomes["ok"] += 1
    assert outcomes["rejected"] >= 10 and outcomes["ok"] >= 1, outcomes


# --------------------------------------------------------------------------------------------------------------------
# Bounded cost per record


@pytest.fixture(scope="module")
def bombs(real: dict[str, bytes]) -> dict[str, tuple[str, bytes, str]]:
    """name -> (format, record, reason fragment): a real record plus millions of tiny parts."""
    sc, ex = real["scenario"], real["tf_example"]
    return {
        "6 MB of empty map features": ("scenario", sc + b"\x42\x00" * 3_000_000,
                                       f"more than {LIMITS.map_features} map features"),
        "12 MB of empty map features": ("scenario", sc + b"\x42\x00" * 6_000_000,
                                        f"more than {LIMITS.map_features} map features"),
        "6 MB of empty tracks": ("scenario", sc + b"\x12\x00" * 3_000_000, f"more than {LIMITS.tracks} tracks"),
        "6 MB of unknown fields": ("scenario", sc + b"\xf8\x01\x00" * 2_000_000,
                                   f"more than {LIMITS.top_level_fields} top-level fields"),
        "a track of 3 M empty states": ("scenario", sc + _ld(2, b"\x1a\x00" * 3_000_000),
                                        "has 3000000 states, expected 91"),
        "a lane of 3 M empty points": ("scenario", sc + _ld(8, _ld(3, b"\x42\x00" * 3_000_000)),
                                       f"map points, more than the limit of {LIMITS.map_points}"),
        "1.5 M timestamps": ("scenario", sc + _ld(1, b"\x00" * 8 * 1_500_000),
                           f"timestamps (steps), more than the limit of {LIMITS.steps}"),
        "6 MB of empty tf.Example features": ("tf_example", _ld(1, _ld(1, b"") * 3_000_000),
                                              f"more than {LIMITS.example_features} features"),
        "3 M roadgraph samples": ("tf_example", ex + _ld(1, _ld(1, _ld(1, b"roadgraph_samples/id")
                                                              + _ld(2, _ld(3, _ld(1, b"\x01" * 3_000_000))))),
                                  f"roadgraph samples, more than the limit of {LIMITS.map_points}"),
    }


BOMBS = ["6 MB of empty map features", "12 MB of empty map features", "6 MB of empty tracks",
         "6 MB of unknown fields", "a track of 3 M empty states", "a lane of 3 M empty points", "1.5 M timestamps",
         "6 MB of empty tf.Example features", "3 M roadgraph samples"]
_COUNTED_UNPARSED = {"6 MB of empty map features", "12 MB of empty map features", "6 MB of empty tracks",
                     "6 MB of unknown fields", "6 MB of empty tf.Example features"}


@pytest.mark.parametrize("name", BOMBS)
def test_records_of_millions_of_tiny_parts_are_refused_with_a_reason(name: str, bombs, real, tmp_path: Path):
    fmt, data, reason = bombs[name]
    path = _write(tmp_path / "bomb.tfrecord", [data, real[fmt]])
    tracemalloc.start()
    try:
        got, errors = _read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert got == [1], errors
    (err,) = errors
    assert isinstance(err, RecordFormatError) and err.record == 0 and reason in err.reason, err.reason
    if name in _COUNTED_UNPARSED:  # refused from a count on the wire, before the parser allocates anything
        assert "refused unparsed" in err.reason
        assert peak < 2 * len(data) + (40 << 20), peak  # the record's bytes and the good record's arrays
