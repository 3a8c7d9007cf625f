"""Reading WOMD files end to end: the real samples, format detection, both formats of one synthetic scene, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from occflow_data.errors import CorruptRecordError, OccflowError, RecordFormatError, ScenarioValidationError
from occflow_data.readers import detect_format, iter_records, iter_scenarios, read_scenarios
from occflow_data.readers.protos import scenario_pb2
from occflow_data.readers.scenario_proto import scenario_to_proto
from occflow_data.readers.tfrecord import TFRecordWriter
from occflow_data.scenario import MapKind, ObjectType, SourceRef
from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord


def test_real_scenario_file(scenario_file: Path):
    assert detect_format(scenario_file) == "scenario"
    (s,) = read_scenarios(scenario_file)
    assert s.scenario_id == "637f20cafde22ff8"
    assert s.source == SourceRef(str(scenario_file), 0, 0, "scenario")
    assert s.tracks.shape == (83, 91) and s.num_steps == 91 and s.current_time_index == 10
    assert s.sdc_index == 82 and s.tracks.valid[82, 10]
    assert s.map.num_elements == 301 and s.map.num_points == 19636
    assert np.bincount(s.map.kinds, minlength=8).tolist() == [0, 199, 59, 28, 8, 4, 3, 0]
    # Lane type 2 (surface street) -> 2, road line type 6 (solid single yellow) -> 11, edges 1/2 -> 15/16.
    assert dict(zip(*np.unique(s.map.types, return_counts=True))) == {
        2: 198, 3: 1, 6: 24, 7: 18, 11: 17, 15: 15, 16: 13, 17: 8, 18: 4, 19: 3
    }
    assert s.traffic_lights.valid.shape == (91, 12) and s.traffic_lights.valid.sum() == 1092
    assert np.bincount(s.traffic_lights.states[s.traffic_lights.valid]).tolist() == [540, 228, 0, 0, 324]
    assert np.bincount(s.tracks.object_types).tolist() == [0, 70, 10, 3]
    assert s.tracks_to_predict.tolist() == [72, 43, 42] and s.difficulty.tolist() == [1, 1, 2]
    assert s.timestamps[:3].tolist() == [0.0, 0.10002, 0.20004]
    # Doubles stay float64; the first state of track 0 as stored in the proto.
    assert s.tracks.x.dtype == np.float64 and s.tracks.x[0, 0] == -7792.00341796875
    assert s.tracks.y[0, 0] == -6685.171875 and s.tracks.z[0, 0] == -184.56889502760163
    assert s.tracks.length[0, 0] == np.float32(4.77667904) and s.tracks.heading[0, 0] == np.float32(-1.54528213)
    # Values of invalid states are zeroed (the file carries stale numbers there).
    assert (~s.tracks.valid).sum() == 2957 and np.all(s.tracks.x[~s.tracks.valid] == 0)
    # A stop sign is the single point of its position.
    stop = np.flatnonzero(s.map.kinds == MapKind.STOP_SIGN)[0]
    assert s.map.ids[stop] == 594
    assert s.map.element(stop).tolist() == [[-7884.1124340439, -6739.495882592333, -182.6658743382579]]


def test_real_example_file(example_file: Path):
    assert detect_format(example_file) == "tf_example"
    (s,) = read_scenarios(example_file)
    assert s.scenario_id == "a3bb37c25ce56418"
    assert s.source == SourceRef(str(example_file), 0, 0, "tf_example")
    assert s.tracks.shape == (128, 91) and s.current_time_index == 10
    assert int(s.tracks.valid[:, 10].sum()) == 73
    assert s.sdc_index == 8 and s.tracks.valid[8, 10]
    assert np.bincount(s.tracks.object_types).tolist() == [0, 119, 8, 1]
    assert s.tracks_to_predict.tolist() == list(range(8))
    assert s.objects_of_interest.tolist() == [7, 333]
    # 20,000 roadgraph samples in 254 runs of one id each.
    assert s.map.num_points == 20000 and s.map.num_elements == 254
    assert np.bincount(s.map.kinds).tolist() == [0, 131, 78, 45]
    assert s.traffic_lights.valid.shape == (91, 16) and s.traffic_lights.valid.sum() == 1223
    assert s.timestamps[[0, 1, 10, 90]].tolist() == [0.0, 0.099979, 0.99921, 8.97472]
    assert np.all(s.tracks.length[~s.tracks.valid] == 0)


def _float32_xyz(tracks):
    return dataclasses.replace(tracks, **{k: getattr(tracks, k).astype(np.float32).astype(np.float64) for k in "xyz"})


def _assert_same(a, b, skip=()):
    for f in dataclasses.fields(a):
        if f.name in skip or not f.compare:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(x):
            _assert_same(x, y)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_synthetic_scene_reads_the_same_from_both_formats(tmp_path: Path):
    scenes = generate_scenarios(3, seed=7)
    write_scenario_tfrecord(tmp_path / "s.tfrecord", scenes)
    write_example_tfrecord(tmp_path / "e.tfrecord", scenes)
    assert detect_format(tmp_path / "s.tfrecord") == "scenario"
    assert detect_format(tmp_path / "e.tfrecord") == "tf_example"
    from_proto = read_scenarios(tmp_path / "s.tfrecord")
    from_example = read_scenarios(tmp_path / "e.tfrecord")
    for i, (orig, p, e) in enumerate(zip(scenes, from_proto, from_example)):
        assert p.source.record == e.source.record == i
        _assert_same(orig, p)  # the Scenario proto round trip is exact
        _assert_same(_float32_xyz(p.tracks), e.tracks)  # tf.Example holds float32
        for name in ("scenario_id", "sdc_index", "current_time_index", "timestamps", "tracks_to_predict",
                     "difficulty", "objects_of_interest"):
            np.testing.assert_array_equal(getattr(p, name), getattr(e, name), err_msg=name)
        # Traffic lights: same entries, float32 stop points; tf.Example pads to 16 slots.
        lp, le = p.traffic_lights, e.traffic_lights
        n = lp.num_slots
        assert le.num_slots == 16 and not le.valid[:, n:].any()
        np.testing.assert_array_equal(lp.valid, le.valid[:, :n])
        np.testing.assert_array_equal(lp.states, le.states[:, :n])
        np.testing.assert_array_equal(lp.lane_ids, le.lane_ids[:, :n])
        np.testing.assert_array_equal(lp.stop_points.astype(np.float32), le.stop_points[:, :n])
        # Map: same elements and points; tf.Example has no kinds, so an untyped element loses its kind.
        np.testing.assert_array_equal(p.map.ids, e.map.ids)
        np.testing.assert_array_equal(p.map.types, e.map.types)
        np.testing.assert_array_equal(p.map.offsets, e.map.offsets)
        np.testing.assert_array_equal(p.map.points.astype(np.float32), e.map.points)
        typed = p.map.types != 0
        np.testing.assert_array_equal(p.map.kinds[typed], e.map.kinds[typed])
        assert np.all(e.map.kinds[~typed] == MapKind.UNKNOWN)


def _write(path: Path, payloads: list[bytes]) -> Path:
    with TFRecordWriter(path) as w:
        for p in payloads:
            w.write(p)
    return path


@pytest.fixture(scope="module")
def good_protos() -> list[bytes]:
    return [scenario_to_proto(s).SerializeToString() for s in generate_scenarios(3, seed=3)]


def test_unparseable_record_is_reported_and_skipped(tmp_path: Path, good_protos: list[bytes]):
    path = _write(tmp_path / "mixed.tfrecord", [good_protos[0], b"\xff\xff\xff garbage", good_protos[2]])
    with pytest.raises(RecordFormatError) as e:
        read_scenarios(path)
    assert (e.value.path, e.value.record) == (str(path), 1)
    assert e.value.offset == 16 + len(good_protos[0]) and "cannot parse as a scenario record" in e.value.reason
    errors: list[OccflowError] = []
    got = [s.source.record for s in iter_scenarios(path, on_error=errors.append)]
    assert got == [0, 2]
    assert [(type(x), x.record) for x in errors] == [(RecordFormatError, 1)]


def test_invalid_scenario_is_rejected_with_its_record(tmp_path: Path, good_protos: list[bytes]):
    msg = scenario_pb2.Scenario.FromString(good_protos[1])
    msg.tracks[msg.sdc_track_index].states[10].valid = False
    path = _write(tmp_path / "bad_sdc.tfrecord", [good_protos[0], msg.SerializeToString()])
    errors: list[OccflowError] = []
    assert [s.source.record for s in iter_scenarios(path, on_error=errors.append)] == [0]
    (err,) = errors
    assert isinstance(err, ScenarioValidationError) and err.record == 1 and err.path == str(path)
    assert "is not valid at the current step 10" in err.reason
    # Without validation the record reads.
    assert len(read_scenarios(path, validate=False)) == 2


def test_corrupt_frame_is_reported_with_offset(tmp_path: Path, good_protos: list[bytes]):
    path = _write(tmp_path / "c.tfrecord", good_protos)
    raw = bytearray(path.read_bytes())
    second = 16 + len(good_protos[0])
    raw[second + 12 + 100] ^= 1
    path.write_bytes(bytes(raw))
    errors: list[OccflowError] = []
    assert [s.source.record for s in iter_scenarios(path, on_error=errors.append)] == [0, 2]
    assert [(type(x), x.record, x.offset) for x in errors] == [(CorruptRecordError, 1, second)]


def test_detect_format_errors(tmp_path: Path):
    empty = tmp_path / "empty.tfrecord"
    empty.write_bytes(b"")
    with pytest.raises(RecordFormatError, match="empty file"):
        detect_format(empty)
    other = _write(tmp_path / "other.tfrecord", [b"\x08\x01\x10\x02"])
    with pytest.raises(RecordFormatError, match="neither a WOMD Scenario proto nor a WOMD tf.Example") as e:
        detect_format(other)
    assert (e.value.path, e.value.record, e.value.offset) == (str(other), 0, 0)
    errors: list[OccflowError] = []
    assert list(iter_scenarios(other, on_error=errors.append)) == []
    assert len(errors) == 1


def test_track_with_wrong_number_of_states_names_the_track(tmp_path: Path, good_protos: list[bytes]):
    msg = scenario_pb2.Scenario.FromString(good_protos[0])
    del msg.tracks[3].states[-1]
    path = _write(tmp_path / "short.tfrecord", [msg.SerializeToString()])
    with pytest.raises(RecordFormatError, match=rf"track 3 \(id {msg.tracks[3].id}\) has 90 states, expected 91"):
        read_scenarios(path)


def test_synth_fixture_is_readable(synth_tfrecord: Path):
    scenes = read_scenarios(synth_tfrecord)
    assert len(scenes) == 4 and [s.source.record for s in scenes] == [0, 1, 2, 3]
    assert all(s.tracks.of_type(ObjectType.VEHICLE).sum() >= 10 for s in scenes)
    assert len(list(iter_records(synth_tfrecord))) == 4
