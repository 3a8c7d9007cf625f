"""Challenge submission files: quantization, naming, sharding, filtering, and rejection of malformed files."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from occflow_data.metrics.submission import (
    ScenarioPredictionArrays,
    SubmissionError,
    SubmissionInfo,
    quantize_flow,
    quantize_occupancy,
    read_scenario_ids,
    read_submission,
    submission_file_name,
    write_submission_files,
)
from occflow_data.readers.protos import occupancy_flow_submission_pb2 as pb

INFO = SubmissionInfo(
    account_name="me@example.com",
    unique_method_name="occflow-test",
    authors=("A. Author", "B. Author"),
    affiliation="occflow",
    description="test submission",
    method_link="https://example.com/method",
    uses_lidar_data=False,
    uses_camera_data=False,
    uses_public_model_pretraining=True,
    num_model_parameters="1.5M",
    public_model_names=("timm/regnetx_320",),
)


def _prediction(sid: str, seed: int) -> ScenarioPredictionArrays:
    rng = np.random.default_rng(seed)
    return ScenarioPredictionArrays(
        scenario_id=sid,
        observed_occupancy=rng.random((8, 256, 256), dtype=np.float32),
        occluded_occupancy=rng.random((8, 256, 256), dtype=np.float32),
        flow=((rng.random((8, 256, 256, 2), dtype=np.float32) - 0.5) * 300).astype(np.float32),
    )


def test_quantization_rounds_half_to_even_and_clips():
    p = np.array([0.0, 1.0, 0.5 / 255, 1.5 / 255, 254.5 / 255, -0.2, 1.7, 0.4], np.float32)
    np.testing.assert_array_equal(quantize_occupancy(p), np.round(np.clip(p, 0, 1) * np.float32(255)).astype(np.uint8))
    assert quantize_occupancy(np.array([0.0, 1.0, -3.0, 9.0], np.float32)).tolist() == [0, 255, 0, 255]
    f = np.array([-200.0, -128.4, -127.5, -0.5, 0.5, 1.5, 126.6, 127.5, 400.0], np.float32)
    assert quantize_flow(f).tolist() == [-128, -128, -128, 0, 0, 2, 127, 127, 127]
    assert quantize_flow(f).dtype == np.int8


def test_file_names():
    assert submission_file_name(3, 150) == "occupancy_flow_submission.binproto-00003-of-00150"
    with pytest.raises(ValueError, match="outside"):
        submission_file_name(2, 2)


def test_round_trip_shards_filter_and_dequantize(tmp_path: Path):
    preds = [_prediction(f"sid{i}", i) for i in range(5)]
    paths = write_submission_files(tmp_path / "sub", iter(preds), INFO, num_shards=2,
                                   scenario_ids=["sid0", "sid1", "sid3", "sid4", "never"])
    assert [p.name for p in paths] == ["occupancy_flow_submission.binproto-00000-of-00002",
                                       "occupancy_flow_submission.binproto-00001-of-00002"]
    assert sorted(q.name for q in (tmp_path / "sub").iterdir()) == [p.name for p in paths]  # no temporaries left
    msgs = [pb.ChallengeSubmission.FromString(p.read_bytes()) for p in paths]
    assert [[s.scenario_id for s in m.scenario_predictions] for m in msgs] == [["sid0", "sid3"], ["sid1", "sid4"]]
    m = msgs[0]
    assert (m.account_name, m.unique_method_name, list(m.authors), m.num_model_parameters) == \
        ("me@example.com", "occflow-test", ["A. Author", "B. Author"], "1.5M")
    assert m.uses_public_model_pretraining and not m.uses_lidar_data and list(m.public_model_names) == ["timm/regnetx_320"]
    wp = m.scenario_predictions[1].waypoints[6]
    raw = np.frombuffer(zlib.decompress(wp.all_vehicles_flow), np.int8).reshape(256, 256, 2)
    np.testing.assert_array_equal(raw, quantize_flow(preds[3].flow[6]))
    raw = np.frombuffer(zlib.decompress(wp.observed_vehicles_occupancy), np.uint8).reshape(256, 256)
    np.testing.assert_array_equal(raw, quantize_occupancy(preds[3].observed_occupancy[6]))

    got = read_submission(tmp_path / "sub")  # a directory of files
    assert sorted(got) == ["sid0", "sid1", "sid3", "sid4"] and len(got) == 4
    assert got.info == INFO
    assert got.source("sid4") == (paths[1], 1)
    for p in (preds[0], preds[4]):
        arr = got[p.scenario_id]
        assert arr["observed_occupancy"].dtype == np.float32 and arr["flow"].dtype == np.float32
        np.testing.assert_array_equal(arr["observed_occupancy"], quantize_occupancy(p.observed_occupancy) / np.float32(255))
        np.testing.assert_array_equal(arr["occluded_occupancy"], quantize_occupancy(p.occluded_occupancy) / np.float32(255))
        np.testing.assert_array_equal(arr["flow"], quantize_flow(p.flow).astype(np.float32))
        assert np.abs(arr["observed_occupancy"] - p.observed_occupancy).max() <= 0.5 / 255 + 1e-7
    assert sorted(read_submission([paths[1]], scenario_ids=["sid1", "sid4", "x"])) == ["sid1", "sid4"]


def test_empty_shards_are_still_written(tmp_path: Path):
    paths = write_submission_files(tmp_path, [_prediction("only", 0)], INFO, num_shards=3)
    assert len(paths) == 3
    assert sorted(read_submission(paths)) == ["only"]


def test_writer_rejects_bad_arguments(tmp_path: Path):
    with pytest.raises(ValueError, match="predicted twice"):
        write_submission_files(tmp_path, [_prediction("a", 0), _prediction("a", 1)], INFO, num_shards=1)
    with pytest.raises(ValueError, match="num_shards"):
        write_submission_files(tmp_path, [], INFO, num_shards=0)
    with pytest.raises(ValueError, match=r"flow must have shape \(8, 256, 256, 2\)"):
        ScenarioPredictionArrays("a", np.zeros((8, 256, 256)), np.zeros((8, 256, 256)), np.zeros((8, 256, 256)))
    with pytest.raises(ValueError, match="non-finite"):
        ScenarioPredictionArrays("a", np.full((8, 256, 256), np.nan), np.zeros((8, 256, 256)), np.zeros((8, 256, 256, 2)))
    with pytest.raises(ValueError, match="SubmissionInfo.account_name must be a non-empty string"):
        SubmissionInfo("", "m", ("a",), "x", "d", "l", False, False, False, "1")
    with pytest.raises(ValueError, match="authors"):
        SubmissionInfo("me", "m", (), "x", "d", "l", False, False, False, "1")
    with pytest.raises(ValueError, match="uses_camera_data must be a bool"):
        SubmissionInfo("me", "m", ("a",), "x", "d", "l", False, "no", False, "1")


def _valid_message(ids: list[str]) -> pb.ChallengeSubmission:
    m = pb.ChallengeSubmission()
    m.account_name, m.unique_method_name, m.affiliation = "me", "m", "x"
    m.description, m.method_link, m.num_model_parameters = "d", "l", "1"
    m.uses_lidar_data = m.uses_camera_data = m.uses_public_model_pretraining = False
    m.authors.append("a")
    for sid in ids:
        sp = m.scenario_predictions.add()
        sp.scenario_id = sid
        for _ in range(8):
            wp = sp.waypoints.add()
            wp.observed_vehicles_occupancy = zlib.compress(bytes(256 * 256))
            wp.occluded_vehicles_occupancy = zlib.compress(bytes(256 * 256))
            wp.all_vehicles_flow = zlib.compress(bytes(256 * 256 * 2))
    return m


def _write(path: Path, m: pb.ChallengeSubmission) -> Path:
    path.write_bytes(m.SerializeToString())
    return path


def test_reader_rejects_malformed_files(tmp_path: Path):
    good = _write(tmp_path / "good", _valid_message(["s1", "s2"]))
    assert sorted(read_submission(good)) == ["s1", "s2"]

    junk = tmp_path / "junk"
    junk.write_bytes(b"\xff\xff\xff\xff not a proto")
    with pytest.raises(SubmissionError, match=r"junk: not a ChallengeSubmission proto"):
        read_submission(junk)

    m = _valid_message(["s1"])
    m.ClearField("account_name")
    with pytest.raises(SubmissionError, match=r"missing \['account_name'\]"):
        read_submission(_write(tmp_path / "noacct", m))

    m = _valid_message(["s1", "s2"])
    del m.scenario_predictions[1].waypoints[7]
    with pytest.raises(SubmissionError, match=r"short, record 1: scenario s2 has 7 waypoints, expected 8"):
        read_submission(_write(tmp_path / "short", m))

    m = _valid_message(["s1"])
    m.scenario_predictions[0].waypoints[3].all_vehicles_flow = zlib.compress(bytes(256 * 256))
    with pytest.raises(SubmissionError, match=r"scenario s1: waypoint 3 all_vehicles_flow holds 65536 bytes, "
                                              r"expected 131072"):
        read_submission(_write(tmp_path / "size", m))

    m = _valid_message(["s1"])
    m.scenario_predictions[0].waypoints[2].observed_vehicles_occupancy = b"not zlib"
    with pytest.raises(SubmissionError, match=r"scenario s1: waypoint 2 observed_vehicles_occupancy is not zlib"):
        read_submission(_write(tmp_path / "zlib", m))

    m = _valid_message(["s1"])
    m.scenario_predictions[0].waypoints[0].ClearField("occluded_vehicles_occupancy")
    with pytest.raises(SubmissionError, match=r"scenario s1: waypoint 0 lacks occluded_vehicles_occupancy"):
        read_submission(_write(tmp_path / "field", m))

    m = _valid_message(["s1"])
    m.scenario_predictions.add()
    with pytest.raises(SubmissionError, match=r"noid, record 1: a scenario prediction has no scenario_id"):
        read_submission(_write(tmp_path / "noid", m))

    other = _write(tmp_path / "other", _valid_message(["s3", "s2"]))
    with pytest.raises(SubmissionError, match=r"other, record 1: scenario s2 is predicted again \(first in .*good"):
        read_submission([good, other])

    with pytest.raises(SubmissionError, match=r"good, record 1: scenario s2 is not in the scenario-id list"):
        read_submission(good, scenario_ids=["s1"])

    (tmp_path / "emptydir").mkdir()
    with pytest.raises(SubmissionError, match="no occupancy_flow_submission.binproto"):
        read_submission(tmp_path / "emptydir")


def test_read_scenario_ids(tmp_path: Path):
    f = tmp_path / "testing_scenario_ids.txt"
    f.write_text("a1b2\n\n  c3d4 \r\ne5f6\n\t\n637f20cafde22ff8")
    assert read_scenario_ids(f) == ["a1b2", "c3d4", "e5f6", "637f20cafde22ff8"]


@pytest.mark.parametrize("content, reason", [
    (b"a1b2\nc3\xffd4\n", r"ids.txt: line 2: not UTF-8 text \(byte b'\\xff' at column 3\)"),
    (b"a1b2\n\nx\x07y\n", r"ids.txt: line 3: scenario id 'x\\x07y' holds the control or unassigned character"),
    (b"a1b2\nc3d4\n a1b2\n", r"ids.txt: line 3: scenario id a1b2 is already listed on line 1"),
])
def test_bad_scenario_id_lists_name_file_and_line(tmp_path: Path, content: bytes, reason: str):
    from occflow_data.metrics.submission import ScenarioIdsError

    f = tmp_path / "ids.txt"
    f.write_bytes(content)
    with pytest.raises(ScenarioIdsError, match=reason) as e:
        read_scenario_ids(f)
    assert "\n" not in str(e.value)


def test_streamed_files_are_the_serialized_message(tmp_path: Path):
    """Each file is byte for byte SerializeToString of the whole ChallengeSubmission (method fields 8-12 last)."""
    from occflow_data.metrics.submission import _add_scenario, _fill_info

    preds = [_prediction(f"sid{i}", i) for i in range(3)]
    paths = write_submission_files(tmp_path, iter(preds), INFO, num_shards=2)
    for k, path in enumerate(paths):
        whole = pb.ChallengeSubmission()
        _fill_info(whole, INFO)
        for p in preds[k::2]:
            _add_scenario(whole, p)
        assert path.read_bytes() == whole.SerializeToString()


def test_upload_archive_holds_the_files_at_its_top_level(tmp_path: Path):
    from occflow_data.metrics.submission import archive_members, write_submission_archive

    paths = write_submission_files(tmp_path / "sub", [_prediction("s0", 0), _prediction("s1", 1)], INFO, num_shards=2)
    archive = write_submission_archive(paths, tmp_path / "sub" / "submission.tar.gz")
    members = archive_members(archive)
    assert members == {p.name: p.read_bytes() for p in paths}
    assert sorted(read_submission(paths)) == ["s0", "s1"]
    again = write_submission_archive(paths, tmp_path / "again.tar.gz")
    assert again.read_bytes() == archive.read_bytes()  # deterministic bytes
    assert not [p for p in (tmp_path / "sub").iterdir() if p.name.startswith(".")]


def test_deferred_payload_checks_and_compressed_transport(tmp_path: Path):
    import pickle

    m = _valid_message(["s1", "s2"])
    m.scenario_predictions[1].waypoints[5].occluded_vehicles_occupancy = zlib.compress(bytes(7))
    path = _write(tmp_path / "late", m)
    with pytest.raises(SubmissionError, match=r"late, record 1: scenario s2: waypoint 5 occluded_vehicles_occupancy "
                                              r"holds 7 bytes, expected 65536"):
        read_submission(path)
    sub = read_submission(path, check_payloads=False)
    assert "s2" in sub and "s3" not in sub  # membership does not decode
    assert sub["s1"]["flow"].shape == (8, 256, 256, 2)
    with pytest.raises(SubmissionError, match=r"late, record 1: scenario s2: waypoint 5 occluded"):
        sub["s2"]
    enc = pickle.loads(pickle.dumps(sub.encoded("s2")))
    with pytest.raises(SubmissionError, match=r"late, record 1: scenario s2: waypoint 5 occluded"):
        enc.check()

    preds = [_prediction("a", 3)]
    sub = read_submission(write_submission_files(tmp_path / "ok", preds, INFO, num_shards=1))
    enc = sub.encoded("a")
    assert sum(len(b) for wp in enc.payloads for b in wp) < 8 * (2 * 65536 + 131072)
    got = pickle.loads(pickle.dumps(enc)).decode()
    for k, v in sub["a"].items():
        assert got[k].tobytes() == v.tobytes()
    np.testing.assert_array_equal(got["occluded_occupancy"],
                                  quantize_occupancy(preds[0].occluded_occupancy).astype(np.float32) / np.float32(255))
