"""`occflow-data rasterize` on Argoverse 2 scenario directories, end to end: detection, grouping into tasks, the
dataset's metadata and manifest, validate / inspect / render, evaluate, bad scenes rejected, the test split."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from occflow_data import open_dataset
from occflow_data.cli.main import cli
from occflow_data.metrics.evaluate import GT_COLUMNS, evaluate_dataset
from occflow_data.metrics.submission import (ScenarioPredictionArrays, SubmissionError, SubmissionInfo,
                                             write_submission_files)
from occflow_data.readers.av2_inputs import group_scenario_dirs
from occflow_data.readers.av2 import scenario_files

INFO = SubmissionInfo("me@example.com", "occflow-test", ("A. Author",), "occflow", "test", "https://example.com",
                      False, False, False, "1M")


def _run(*args: str):
    res = CliRunner().invoke(cli, ["-q", *args])
    return res


@pytest.fixture(scope="module")
def av2_dataset(av2_synth, tmp_path_factory) -> Path:
    """The 3 synthetic scenes rasterized at the av2 grid from a glob of their directories."""
    out = tmp_path_factory.mktemp("av2ds") / "ds"
    parent = av2_synth["train"][0].parent
    res = _run("rasterize", f"{parent}/*", "--out", str(out), "--grid", "av2")
    assert res.exit_code == 0, res.output
    return out


def test_the_dataset_says_its_timeline(av2_dataset: Path, av2_synth):
    meta = json.loads((av2_dataset / "metadata.json").read_text())
    assert meta["grid"]["name"] == "av2" and meta["grid"]["num_waypoints"] == 6
    assert meta["ground_truth"]["waypoints"]["count"] == 6
    assert meta["ground_truth"]["waypoints"]["step"] == [59, 69, 79, 89, 99, 109]
    assert meta["ground_truth"]["waypoints"]["current_step"] == 49
    assert meta["keys"]["gt_vehicles_flow"]["shape"] == [6, 256, 256, 2]
    src = meta["source_dataset"]
    assert src["object_types"]["bus"] == {"object_type": "VEHICLE", "length_m": 12.0, "width_m": 2.55,
                                          "height_m": 0.0, "size_source": src["object_types"]["bus"]["size_source"]}
    assert "height" in src["unfilled_input_2d_channels"] and "traffic_light_go" in src["unfilled_input_2d_channels"]
    rows = pq.read_table(av2_dataset / "manifest.parquet").to_pylist()
    assert [r["num_waypoints"] for r in rows] == [6, 6, 6]
    assert sorted(r["source_file"] for r in rows) == sorted(str(scenario_files(d)[0]) for d in av2_synth["train"])
    assert "num_waypoints" in meta["manifest_columns"]
    # read by the library: the shapes of the 6 waypoints
    s = open_dataset(av2_dataset)[0]
    assert s["gt_vehicles_observed_occupancy"].shape == (6, 256, 256) and s["input_2d"].shape == (98, 256, 256)


def test_validate_inspect_and_render(av2_dataset: Path, tmp_path: Path):
    assert _run("validate", str(av2_dataset)).exit_code == 0
    res = CliRunner().invoke(cli, ["inspect", str(av2_dataset)])
    assert res.exit_code == 0 and "grid: av2 " in res.output and "[6, 256, 256]" in res.output
    for view, name in (("sheet", "s.png"), ("filmstrip", "f.png"), ("compare", "c.gif")):
        res = _run("inspect", str(av2_dataset), "--render", str(tmp_path / name), "--view", view)
        assert res.exit_code == 0, res.output
        assert (tmp_path / name).stat().st_size > 1000
    res = _run("inspect", str(av2_dataset), "--render", str(tmp_path / "w.png"), "--view", "compare", "--waypoint", "7")
    assert res.exit_code == 2 and "this scenario has 6 waypoints" in res.output


def test_a_perfect_prediction_scores_one(av2_dataset: Path, tmp_path: Path):
    gt = list(open_dataset(av2_dataset, columns=list(GT_COLUMNS)))
    preds = [ScenarioPredictionArrays(s["scenario_id"], s["gt_vehicles_observed_occupancy"],
                                      s["gt_vehicles_occluded_occupancy"], s["gt_vehicles_flow"]) for s in gt]
    paths = write_submission_files(tmp_path / "sub", preds, INFO, num_shards=1)
    res = _run("evaluate", "--shards", str(av2_dataset), "--predictions", str(paths[0]), "--json")
    assert res.exit_code == 0, res.output
    m = json.loads(res.output)
    assert m["num_scenarios"] == 3
    for name in ("vehicles_observed_auc", "vehicles_observed_iou", "vehicles_occluded_auc", "vehicles_occluded_iou"):
        assert m[name] == pytest.approx(1.0, abs=1e-6), name
    assert m["vehicles_flow_epe"] < 0.3  # the submission's flow is rounded to whole cells
    # a WOMD-sized submission (8 waypoints) does not fit this dataset
    eight = [ScenarioPredictionArrays(p.scenario_id, np.zeros((8, 256, 256)), np.zeros((8, 256, 256)),
                                      np.zeros((8, 256, 256, 2))) for p in preds]
    wrong = write_submission_files(tmp_path / "wrong", eight, INFO, num_shards=1)
    with pytest.raises(SubmissionError, match="has 8 waypoints, expected 6"):
        evaluate_dataset(av2_dataset, wrong)


def test_the_real_scenario_rasterizes_from_its_split_directory(av2_scenario_dir: Path, tmp_path: Path):
    out = tmp_path / "real"
    res = _run("rasterize", str(av2_scenario_dir.parent), "--out", str(out), "--grid", "av2-paper")
    assert res.exit_code == 0, res.output
    assert _run("validate", str(out)).exit_code == 0
    s = open_dataset(out)[0]
    assert s["scenario_id"] == av2_scenario_dir.name and s["input_2d"].shape == (98, 768, 768)
    assert s["gt_vehicles_flow"].shape == (6, 256, 256, 2) and s["gt_vehicles_observed_occupancy"].sum() > 0


def test_wrong_grids_and_mixed_inputs_are_refused(av2_synth, synth_tfrecord: Path, tmp_path: Path):
    d = str(av2_synth["train"][0])
    res = _run("rasterize", d, "--out", str(tmp_path / "a"))
    assert res.exit_code == 1 and "--grid paper is for Waymo Open Motion Dataset: use --grid av2-paper or av2" in \
        res.output
    res = _run("rasterize", str(synth_tfrecord), "--out", str(tmp_path / "b"), "--grid", "av2")
    assert res.exit_code == 1 and "are WOMD files" in res.output and "use --grid paper or challenge" in res.output
    res = _run("rasterize", d, str(synth_tfrecord), "--out", str(tmp_path / "c"), "--grid", "av2")
    assert res.exit_code == 1 and "mix WOMD files" in res.output
    res = _run("rasterize", str(tmp_path), "--out", str(tmp_path / "d"), "--grid", "av2")
    assert res.exit_code == 1 and "an Argoverse 2 scenario directory holds a scenario_*.parquet" in res.output


def test_a_bad_scene_is_rejected_and_the_others_kept(av2_synth, tmp_path: Path):
    root = tmp_path / "split"
    for d in av2_synth["train"]:
        shutil.copytree(d, root / d.name)
    broken = root / av2_synth["train"][1].name
    scenario_files(broken)[1].unlink()  # no map
    res = _run("rasterize", str(root), "--out", str(tmp_path / "ds"), "--grid", "av2")
    assert res.exit_code == 0, res.output
    rejects = [json.loads(x) for x in (tmp_path / "ds" / "rejects.jsonl").read_text().splitlines()]
    assert len(rejects) == 1 and rejects[0]["path"] == str(broken.resolve())
    assert "no Argoverse 2 map file" in rejects[0]["reason"]
    assert len(open_dataset(tmp_path / "ds")) == 2
    # a rerun does nothing; after the map is back only that group's task is redone
    again = _run("rasterize", str(root), "--out", str(tmp_path / "ds"), "--grid", "av2")
    assert again.exit_code == 0
    shutil.copy(scenario_files(av2_synth["train"][1])[1], broken)
    assert _run("rasterize", str(root), "--out", str(tmp_path / "ds"), "--grid", "av2").exit_code == 0
    assert len(open_dataset(tmp_path / "ds")) == 3 and (tmp_path / "ds" / "rejects.jsonl").read_text() == ""


def test_the_test_split_gives_input_only_samples_with_the_full_inputs(av2_synth, av2_dataset: Path,
                                                                      tmp_path: Path):
    out = tmp_path / "test"
    res = _run("rasterize", f"{av2_synth['test'][0].parent}/*", "--out", str(out), "--grid", "av2")
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["has_ground_truth"] is False and meta["grid"]["num_waypoints"] == 6
    full = {s["scenario_id"]: s for s in open_dataset(av2_dataset)}
    for s in open_dataset(out):
        assert not any(k.startswith("gt_") for k in s)
        for key in ("input_2d", "input_3d_coords", "input_3d_feats", "sdc_pose"):
            assert np.array_equal(s[key], full[s["scenario_id"]][key]), key
    res = _run("rasterize", str(av2_synth["test"][0]), str(av2_synth["train"][1]), "--out", str(tmp_path / "mix"),
               "--grid", "av2")
    assert res.exit_code == 1 and "mix files with a future" in res.output


def test_directories_are_grouped_into_tasks_by_parent(tmp_path: Path):
    dirs = [tmp_path / p / f"s{i:03d}" for p in ("a", "b") for i in range(5)]
    groups = group_scenario_dirs(dirs, per_task=2)
    assert list(groups) == [tmp_path / "a" / "s000", tmp_path / "a" / "s002", tmp_path / "a" / "s004",
                            tmp_path / "b" / "s000", tmp_path / "b" / "s002", tmp_path / "b" / "s004"]
    assert groups[tmp_path / "a" / "s002"] == (tmp_path / "a" / "s002", tmp_path / "a" / "s003")
    assert sum(len(g) for g in groups.values()) == 10


def test_read_summarises_av2_directories(av2_synth, tmp_path: Path):
    res = CliRunner().invoke(cli, ["read", "--json", str(av2_synth["train"][0].parent)])
    assert res.exit_code == 0, res.output
    rows = [json.loads(x) for x in res.output.splitlines()]
    assert [r["format"] for r in rows] == ["av2"] * 3 and {r["steps"] for r in rows} == {110}
    assert sorted(r["path"] for r in rows) == sorted(str(scenario_files(d)[0]) for d in av2_synth["train"])
    res = CliRunner().invoke(cli, ["read", str(tmp_path)])
    assert res.exit_code == 2 and "no Argoverse 2 scenario directory" in res.output
