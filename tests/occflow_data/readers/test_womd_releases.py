"""Records of every WOMD release: test-split layouts (cut from the real records), v1.2+ lidar / camera fields,
training_20s-length scenes. Real TFRecord files written to tmp_path and read back through iter_scenarios."""

from __future__ import annotations

import dataclasses
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from occflow_data.errors import ScenarioValidationError
from occflow_data.readers import detect_format, iter_records, read_scenarios
from occflow_data.readers.protos import example_pb2, scenario_pb2
from occflow_data.readers.scenario_proto import parse_scenario, scenario_to_proto
from occflow_data.readers.tfrecord import TFRecordWriter
from occflow_data.readers.womd import file_has_future, scenario_from_record
from occflow_data.scenario.steps import history_only
from occflow_data.synth import example_record_to_test_split, generate_long_scenario, scenario_record_to_test_split


def _write(path: Path, *records: bytes) -> Path:
    with TFRecordWriter(path) as w:
        for r in records:
            w.write(r)
    return path


def _assert_same_scene(a, b) -> None:
    assert a.scenario_id == b.scenario_id and a.sdc_index == b.sdc_index
    assert a.current_time_index == b.current_time_index
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    for part in ("tracks", "map", "traffic_lights"):
        for f in dataclasses.fields(getattr(a, part)):
            x, y = getattr(getattr(a, part), f.name), getattr(getattr(b, part), f.name)
            assert x.dtype == y.dtype and x.shape == y.shape, (part, f.name)
            np.testing.assert_array_equal(x, y, err_msg=f"{part}.{f.name}")
    for name in ("tracks_to_predict", "difficulty", "objects_of_interest"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("which", ["scenario", "tf_example"])
def test_test_split_records_read_as_the_history_of_the_full_record(which, scenario_file, example_file, tmp_path):
    src = scenario_file if which == "scenario" else example_file
    data = next(iter_records(src)).data
    cut = (scenario_record_to_test_split if which == "scenario" else example_record_to_test_split)(data)
    if which == "scenario":  # the test split's Scenario layout, as the record holds it
        msg = scenario_pb2.Scenario.FromString(cut)
        assert len(msg.timestamps_seconds) == 11 and msg.current_time_index == 10
        assert {len(t.states) for t in msg.tracks} == {11} and len(msg.dynamic_map_states) == 11
    else:  # still 91 steps, every future field -1 with valid 0
        feats = example_pb2.Example.FromString(cut).features.feature
        assert len(feats["state/future/valid"].int64_list.value) == 128 * 80
        assert set(feats["state/future/valid"].int64_list.value) == {0}
        assert set(feats["state/future/bbox_yaw"].float_list.value) == {-1.0}
        assert set(feats["traffic_light_state/future/valid"].int64_list.value) == {0}
    path = _write(tmp_path / f"testing_{which}.tfrecord", cut)
    assert detect_format(path) == which
    (full,) = read_scenarios(src)
    (test,) = read_scenarios(path)  # validated: an 11-step scene is acceptable
    assert test.num_steps == 11 and test.tracks.num_objects == full.tracks.num_objects
    _assert_same_scene(test, dataclasses.replace(history_only(full), source=None))
    assert file_has_future(path) is False and file_has_future(src) is True


def _varint(v: int) -> bytes:
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def _ld(field: int, body: bytes) -> bytes:
    return _varint((field << 3) | 2) + _varint(len(body)) + body


def _sensor_fields(rng: np.random.Generator, frames: int, laser_bytes: int) -> tuple[bytes, bytes]:
    """Valid wire format of Scenario.compressed_frame_laser_data (12) and frame_camera_tokens (13), v1.2 style:
    per frame 5 lasers with compressed range images and a pose; 8 cameras of packed int32 tokens."""
    lidar, camera = [], []
    for _ in range(frames):
        lasers = b"".join(
            _ld(1, _varint(1 << 3) + _varint(name) + _ld(2, _ld(1, rng.bytes(laser_bytes // 5)) + _ld(4, rng.bytes(64))))
            for name in range(1, 6))
        pose = _ld(3, _ld(1, np.arange(16, dtype="<f8").tobytes()))
        lidar.append(_ld(12, lasers + pose))
    for _ in range(frames):
        cams = b"".join(_ld(1, _varint(1 << 3) + _varint(c) + _ld(2, b"".join(_varint(int(t)) for t in
                                                                           rng.integers(0, 8192, 256))))
                        for c in range(1, 9))
        camera.append(_ld(13, cams))
    return b"".join(lidar), b"".join(camera)


def _peak_bytes(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_lidar_and_camera_fields_are_skipped_without_decoding(scenario_file, tmp_path):
    """The sensor fields of a v1.2+ record (16 MB here) are cut from the bytes before protobuf parses them.

    Two measures: protobuf's own size of the parsed message (ByteSize counts unknown fields it keeps, which
    tracemalloc cannot see: they live in protobuf's arena) equals the plain record's, and the Python-side peak
    while reading stays at the plain record's (no copy of the sensor bytes).
    """
    plain = next(iter_records(scenario_file)).data
    lidar, camera = _sensor_fields(np.random.default_rng(0), frames=11, laser_bytes=1_500_000)
    sensors = lidar + camera
    assert len(sensors) > 16e6
    # Serialized in field order the sensor fields come last; a writer may put them anywhere (camera in front here).
    records = {"at the end": plain + sensors, "in front": camera + plain + lidar}
    (want,) = read_scenarios(scenario_file)
    plain_record = next(iter_records(_write(tmp_path / "plain.tfrecord", plain)))
    plain_peak = _peak_bytes(lambda: scenario_from_record(plain_record, "plain", "scenario"))
    for where, data in records.items():
        path = _write(tmp_path / f"v12_{where.replace(' ', '_')}.tfrecord", data)
        assert detect_format(path) == "scenario", where
        (got,) = read_scenarios(path)
        _assert_same_scene(dataclasses.replace(got, source=None), dataclasses.replace(want, source=None))
        msg, kept = parse_scenario(data)
        assert len(kept) == len(plain) and msg.ByteSize() == len(plain)  # protobuf never saw (nor kept) them
        record = next(iter_records(path))
        peak = _peak_bytes(lambda: scenario_from_record(record, str(path), "scenario"))
        # Reading allocates what the plain record costs, not a copy of the 16 MB of sensor data.
        assert peak < plain_peak + 0.1 * len(sensors), (where, peak, plain_peak)


def test_long_scenes_are_read_and_rejected_with_the_window_option(tmp_path):
    long = generate_long_scenario(seed=2, index=0)
    path = _write(tmp_path / "training_20s.tfrecord", scenario_to_proto(long).SerializeToString())
    (got,) = read_scenarios(path, validate=False)
    assert got.num_steps == 201 and got.tracks.shape[1] == 201 and got.traffic_lights.valid.shape[0] == 201
    with pytest.raises(ScenarioValidationError, match=r"got 201 steps with current index 10; a longer scene "
                       r"\(training_20s has about 200 steps\) is rasterized as 91-step windows with "
                       r"`occflow-data rasterize --window-stride N`") as e:
        read_scenarios(path)
    assert e.value.path == str(path) and e.value.record == 0
