"""`occflow-data synth` and `occflow-data read` through click, on files in a temp dir."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.readers import detect_format, read_scenarios
from occflow_data.synth import generate_scenarios


def test_synth_writes_both_formats(tmp_path: Path):
    runner = CliRunner()
    for fmt in ("scenario", "tf_example"):
        out = tmp_path / "sub" / f"{fmt}.tfrecord"
        res = runner.invoke(cli, ["synth", "--out", str(out), "--scenarios", "2", "--seed", "5", "--format", fmt])
        assert res.exit_code == 0, res.output
        assert f"2 {fmt} records (seed 5)" in res.output
        assert detect_format(out) == fmt
        got = read_scenarios(out)
        want = generate_scenarios(2, seed=5)
        assert [s.scenario_id for s in got] == [s.scenario_id for s in want]
        np.testing.assert_array_equal(got[1].tracks.valid, want[1].tracks.valid)
        np.testing.assert_array_equal(got[1].tracks.x, want[1].tracks.x.astype(np.float32 if fmt != "scenario"
                                                                                   else np.float64))


def test_synth_help_has_examples():
    res = CliRunner().invoke(cli, ["synth", "--help"])
    assert res.exit_code == 0 and "occflow-data synth --out synth.tfrecord --scenarios 8 --seed 0" in res.output


def test_synth_rejects_bad_counts(tmp_path: Path):
    res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x"), "--scenarios", "0"])
    assert res.exit_code == 2 and "0 is not in the range x>=1" in res.output
    assert not (tmp_path / "x").exists()


def test_read_summaries_and_exit_status(tmp_path: Path):
    runner = CliRunner()
    good = tmp_path / "good.tfrecord"
    assert runner.invoke(cli, ["synth", "--out", str(good), "--scenarios", "2"]).exit_code == 0
    res = runner.invoke(cli, ["read", "--json", str(good)])
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in res.output.splitlines()]
    scenes = generate_scenarios(2, seed=0)
    assert [r["scenario_id"] for r in rows] == [s.scenario_id for s in scenes]
    assert [r["tracks"] for r in rows] == [s.tracks.num_objects for s in scenes]
    assert [r["sdc_index"] for r in rows] == [s.sdc_index for s in scenes]
    assert rows[0]["format"] == "scenario" and rows[0]["record"] == 0 and rows[1]["offset"] > 0
    bad = tmp_path / "cut.tfrecord"
    bad.write_bytes(good.read_bytes()[:-10])
    res = runner.invoke(cli, ["read", str(bad)])
    assert res.exit_code == 1
    assert f"{bad}, record 1, byte offset {rows[1]['offset']}: truncated record" in res.output
    assert f"#0 @0 [scenario] {rows[0]['scenario_id']}:" in res.output


def test_synth_writes_test_split_records_of_both_formats(tmp_path: Path):
    """--split testing: what WOMD's test split holds; both formats read back as the same 11-step scenes."""
    from occflow_data.readers.protos import example_pb2, scenario_pb2
    from occflow_data.readers.tfrecord import iter_records
    from occflow_data.scenario.steps import history_only

    runner = CliRunner()
    got = {}
    for fmt in ("scenario", "tf_example"):
        out = tmp_path / f"testing_{fmt}.tfrecord"
        res = runner.invoke(cli, ["synth", "--out", str(out), "--scenarios", "2", "--seed", "3", "--format", fmt,
                                  "--split", "testing"])
        assert res.exit_code == 0, res.output
        assert f"2 {fmt} records of the testing layout (seed 3)" in res.output
        data = next(iter_records(out)).data
        if fmt == "scenario":  # the record itself: 11 timestamps, 11 states per track, current index 10
            msg = scenario_pb2.Scenario.FromString(data)
            assert (len(msg.timestamps_seconds), msg.current_time_index) == (11, 10)
            assert {len(t.states) for t in msg.tracks} == {11} and len(msg.dynamic_map_states) == 11
        else:  # the 91-step layout, every future field invalid
            feats = example_pb2.Example.FromString(data).features.feature
            assert set(feats["state/future/valid"].int64_list.value) == {0}
            assert set(feats["state/future/x"].float_list.value) == {-1.0}
            assert set(feats["traffic_light_state/future/state"].int64_list.value) == {-1}
            assert len(feats["state/future/x"].float_list.value) == 128 * 80
        got[fmt] = read_scenarios(out)
    want = [history_only(s) for s in generate_scenarios(2, seed=3)]
    for fmt, scenes in got.items():
        assert [s.num_steps for s in scenes] == [11, 11]
        for s, w in zip(scenes, want):
            np.testing.assert_array_equal(s.tracks.valid, w.tracks.valid)
            np.testing.assert_array_equal(s.tracks.x, w.tracks.x.astype(np.float32 if fmt != "scenario" else np.float64))
            np.testing.assert_array_equal(s.traffic_lights.states[s.traffic_lights.valid],
                                          w.traffic_lights.states[w.traffic_lights.valid])


def test_synth_training_20s_scenes(tmp_path: Path):
    out = tmp_path / "t20.tfrecord"
    res = CliRunner().invoke(cli, ["synth", "--out", str(out), "--scenarios", "1", "--split", "training_20s"])
    assert res.exit_code == 0, res.output
    (s,) = read_scenarios(out, validate=False)
    assert s.num_steps == 201
    res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x"), "--split", "training_20s",
                                   "--format", "tf_example"])
    assert res.exit_code == 2 and "exist only as Scenario protos" in res.output
