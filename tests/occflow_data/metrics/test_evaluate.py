"""evaluate_submissions on in-memory ground truth, and `occflow-data evaluate` end to end on real shards."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from occflow_data import open_dataset
from occflow_data.cli.main import cli
from occflow_data.metrics import METRIC_NAMES, compute_per_scenario_metrics
from occflow_data.errors import ShardError
from occflow_data.metrics.evaluate import GT_COLUMNS, evaluate_dataset, evaluate_submissions
from occflow_data.metrics.submission import (ScenarioPredictionArrays, SubmissionError, SubmissionInfo, read_submission,
                                             write_submission_files)

INFO = SubmissionInfo("me@example.com", "occflow-test", ("A. Author",), "occflow", "test", "https://example.com",
                      False, False, False, "1M")


def _gt_sample(sid: str, true: dict) -> dict:
    return {"scenario_id": sid, **{f"gt_vehicles_{k}": v for k, v in true.items()}}


def test_scores_matched_scenarios_and_reports_the_rest(official, built_scenes):
    names = ["blobs_0", "flow_outside", "empty_waypoints", "bucket_edges", "all_empty_truth"]
    gt = [_gt_sample(n, built_scenes[n][0]) for n in names]
    preds = {n: built_scenes[n][1] for n in names if n != "bucket_edges"}
    preds["not_in_gt"] = built_scenes["blobs_1"][1]
    res = evaluate_submissions(iter(gt), preds)
    scored = ["blobs_0", "flow_outside", "empty_waypoints", "all_empty_truth"]
    assert list(res.per_scenario) == scored and res.num_scored == 4
    assert res.missing_predictions == ["bucket_edges"]
    assert res.unmatched_predictions == ["not_in_gt"]
    for n in METRIC_NAMES:
        for sid in scored:
            assert res.per_scenario[sid][n] == pytest.approx(official["cases"][sid]["metrics"][n], abs=1e-5)
        assert res.metrics[n] == pytest.approx(np.mean([official["cases"][s]["metrics"][n] for s in scored]), abs=1e-5)
    doc = res.to_json()
    assert set(doc) == set(METRIC_NAMES) | {"num_scenarios", "missing_predictions", "unmatched_predictions",
                                            "per_scenario"}
    assert json.loads(json.dumps(doc)) == doc
    table = res.format_table()
    assert "scored scenarios: 4" in table and "bucket_edges" in table and "not_in_gt" in table
    assert "vehicles_flow_epe" in table

    only = evaluate_submissions(iter(gt), preds, scenario_ids=["blobs_0", "bucket_edges"])
    assert list(only.per_scenario) == ["blobs_0"] and only.missing_predictions == ["bucket_edges"]
    assert only.metrics["vehicles_observed_auc"] == pytest.approx(
        official["cases"]["blobs_0"]["metrics"]["vehicles_observed_auc"], abs=1e-5)


def test_duplicate_ground_truth_raises(built_scenes):
    gt = [_gt_sample("a", built_scenes["small_grid_64"][0])] * 2
    with pytest.raises(ValueError, match="scenario a appears twice"):
        evaluate_submissions(iter(gt), {"a": built_scenes["small_grid_64"][1]})


def test_nothing_scored_gives_zero_means():
    res = evaluate_submissions(iter([]), {})
    assert res.metrics == {n: 0.0 for n in METRIC_NAMES} and res.per_scenario == {}


@pytest.fixture(scope="module")
def rasterized(synth_tfrecord: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 synthetic scenes rasterized at the challenge grid by the real CLI."""
    out = tmp_path_factory.mktemp("evaluate") / "ds"
    res = CliRunner().invoke(cli, ["-q", "rasterize", str(synth_tfrecord), "--out", str(out), "--grid", "challenge",
                                   "--format", "zarr"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return out


def _predictions_from(gt: list[dict], seed: int) -> list[ScenarioPredictionArrays]:
    """Imperfect predictions: the truth blurred with noise, flow off by up to 3 px."""
    rng = np.random.default_rng(seed)
    out = []
    for s in gt:
        obs = np.clip(s["gt_vehicles_observed_occupancy"] * 0.8 + rng.random((8, 256, 256)) * 0.2, 0, 1)
        occ = np.clip(s["gt_vehicles_occluded_occupancy"] * 0.6 + rng.random((8, 256, 256)) * 0.1, 0, 1)
        flow = s["gt_vehicles_flow"] + rng.uniform(-3, 3, (8, 256, 256, 2))
        out.append(ScenarioPredictionArrays(s["scenario_id"], obs, occ, flow))
    return out


def test_cli_end_to_end(rasterized: Path, tmp_path: Path):
    gt = list(open_dataset(rasterized, columns=list(GT_COLUMNS)))
    assert len(gt) == 4
    preds = _predictions_from(gt, 0)
    extra = ScenarioPredictionArrays("not-in-dataset", preds[0].observed_occupancy, preds[0].occluded_occupancy,
                                     preds[0].flow)
    paths = write_submission_files(tmp_path / "sub", preds[1:] + [extra], INFO, num_shards=2)

    res = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(paths[0]),
                                   str(paths[1]), "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["num_scenarios"] == 3
    assert doc["missing_predictions"] == [gt[0]["scenario_id"]]
    assert doc["unmatched_predictions"] == ["not-in-dataset"]

    # Expected: the metrics of the dequantized predictions against the shards' ground truth.
    sub = read_submission(tmp_path / "sub")
    true = {k: np.stack([s[f"gt_vehicles_{k}"] for s in gt[1:]]) for k in
            ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")}
    pred = {k: np.stack([sub[s["scenario_id"]][k] for s in gt[1:]]) for k in
            ("observed_occupancy", "occluded_occupancy", "flow")}
    rows = compute_per_scenario_metrics(true, pred)
    for s, row in zip(gt[1:], rows):
        assert doc["per_scenario"][s["scenario_id"]] == pytest.approx(row, abs=1e-9)
    for n in METRIC_NAMES:
        assert doc[n] == pytest.approx(np.mean([r[n] for r in rows]), abs=1e-9)
    assert 0.5 < doc["vehicles_observed_auc"] <= 1.0 and 0.0 < doc["vehicles_flow_epe"] < 3.0

    table = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(tmp_path / "sub")])
    assert table.exit_code == 0, table.output
    assert "scored scenarios: 3" in table.output and f"{doc['vehicles_observed_iou']:.6f}" in table.output

    ids = tmp_path / "ids.txt"
    ids.write_text("\n".join(s["scenario_id"] for s in gt[1:3]) + "\n")
    bad = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(tmp_path / "sub"),
                                   "--scenario-ids", str(ids)])
    assert bad.exit_code != 0 and "is not in the scenario-id list" in bad.output

    # --subset scores some scenes of a larger submission (others are checked, not scored, not "unmatched")
    sub_res = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(tmp_path / "sub"),
                                       "--subset", str(ids), "--json"], catch_exceptions=False)
    assert sub_res.exit_code == 0, sub_res.output
    part = json.loads(sub_res.stdout.strip().splitlines()[-1])
    assert sorted(part["per_scenario"]) == sorted(s["scenario_id"] for s in gt[1:3])
    assert part["unmatched_predictions"] == ["not-in-dataset"] and part["missing_predictions"] == []
    for n in METRIC_NAMES:
        assert part[n] == pytest.approx(np.mean([r[n] for r in rows[:2]]), abs=1e-9)

    junk = tmp_path / "junk.binproto"
    junk.write_bytes(b"\xff\xff\xff\xff")
    bad = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(junk)])
    assert bad.exit_code != 0 and "junk.binproto: not a ChallengeSubmission proto" in bad.output

    none = write_submission_files(tmp_path / "none", [extra], INFO, num_shards=1)
    bad = CliRunner().invoke(cli, ["evaluate", "--shards", str(rasterized), "--predictions", str(none[0])])
    assert bad.exit_code != 0 and "no scenario of the submission is in the dataset" in bad.output


def test_workers_give_bit_identical_numbers(built_scenes, tmp_path: Path):
    names = ["blobs_0", "flow_outside", "empty_waypoints", "bucket_edges", "all_empty_truth", "random_sparse_0"]
    gt = [_gt_sample(n, built_scenes[n][0]) for n in names]
    preds = {n: built_scenes[n][1] for n in names if n != "bucket_edges"}
    serial = evaluate_submissions(iter(gt), preds, workers=1)
    shared = evaluate_submissions(iter(gt), preds, workers=2)  # arrays through shared memory
    assert shared.per_scenario == serial.per_scenario and list(shared.per_scenario) == list(serial.per_scenario)
    assert shared.metrics == serial.metrics
    assert shared.missing_predictions == serial.missing_predictions == ["bucket_edges"]

    paths = write_submission_files(tmp_path / "sub", [ScenarioPredictionArrays(n, *(p[k] for k in (
        "observed_occupancy", "occluded_occupancy", "flow"))) for n, p in preds.items()], INFO, num_shards=2)
    sub = read_submission(paths)
    serial = evaluate_submissions(iter(gt), sub, workers=1)
    encoded = evaluate_submissions(iter(gt), sub, workers=3)  # predictions travel compressed
    assert encoded.per_scenario == serial.per_scenario and encoded.metrics == serial.metrics
    with pytest.raises(ValueError, match="workers must be >= 1"):
        evaluate_submissions(iter(gt), sub, workers=0)


def test_every_scenario_travels_through_shared_memory(built_scenes, monkeypatch):
    """The blocks of a chunk are freed when its rows are back, so a ring of one block per scenario in flight carries
    every scenario of a longer run (none falls back to pickling)."""
    from occflow_data.parallel import SharedArrayRing

    names = ["blobs_0", "flow_outside", "empty_waypoints", "all_empty_truth", "random_sparse_0"]
    gt = [_gt_sample(f"{n}-{k}", built_scenes[n][0]) for k in range(3) for n in names]  # 15 > 4 in flight
    preds = {s["scenario_id"]: built_scenes[s["scenario_id"].rsplit("-", 1)[0]][1] for s in gt}
    put = SharedArrayRing.put
    shipped: list[bool] = []

    def counting_put(ring, arrays):
        ref = put(ring, arrays)
        shipped.append(ref is not None)
        return ref

    monkeypatch.setattr(SharedArrayRing, "put", counting_put)
    two = evaluate_submissions(iter(gt), preds, workers=2)
    assert shipped == [True] * len(gt)
    monkeypatch.undo()
    assert two.per_scenario == evaluate_submissions(iter(gt), preds, workers=1).per_scenario
    assert list(two.per_scenario) == [s["scenario_id"] for s in gt]


def test_dataset_evaluation_with_workers(rasterized: Path, tmp_path: Path, monkeypatch):
    import occflow_data.metrics.evaluate as ev
    from occflow_data.metrics.evaluate import evaluate_dataset
    from occflow_data.readers.protos import occupancy_flow_submission_pb2 as pb

    monkeypatch.setattr(ev, "_CHUNK_LIGHT", 1)  # one scenario a task: 3 tasks, so the 2 workers do start

    gt = list(open_dataset(rasterized, columns=list(GT_COLUMNS)))
    preds = _predictions_from(gt, 1)
    extra = ScenarioPredictionArrays("not-in-dataset", *(getattr(preds[0], k) for k in (
        "observed_occupancy", "occluded_occupancy", "flow")))
    paths = write_submission_files(tmp_path / "sub", preds[:3] + [extra], INFO, num_shards=2)
    one = evaluate_dataset(rasterized, paths, workers=1)
    seen: list[tuple[int, int | None]] = []
    two = evaluate_dataset(rasterized, paths, workers=2, progress=lambda done, total: seen.append((done, total)))
    assert one.to_json() == two.to_json()  # workers read the shards themselves
    assert seen == [(1, 3), (2, 3), (3, 3)]  # progress once per scored scenario, with the total known up front
    assert one.num_scored == 3 and one.unmatched_predictions == ["not-in-dataset"]

    # a payload error surfaces from a worker unchanged (file, record, reason), for a scored scenario and for an
    # unmatched one alike
    for sid in (gt[1]["scenario_id"], "not-in-dataset"):
        msgs = [pb.ChallengeSubmission.FromString(p.read_bytes()) for p in paths]
        f, i = next((f, i) for f, m in enumerate(msgs) for i, sp in enumerate(m.scenario_predictions)
                    if sp.scenario_id == sid)
        msgs[f].scenario_predictions[i].waypoints[6].all_vehicles_flow = b"junk"
        bad = tmp_path / f"bad-{f}-{i}"
        bad.mkdir()
        bad_paths = []
        for j, m in enumerate(msgs):
            bad_paths.append(bad / paths[j].name)
            bad_paths[-1].write_bytes(m.SerializeToString())
        with pytest.raises(SubmissionError, match=rf"{bad_paths[f].name}, record {i}: scenario {sid}: waypoint 6 "
                                                  r"all_vehicles_flow is not zlib data"):
            evaluate_dataset(rasterized, bad_paths, workers=2)


def test_a_handful_of_scenarios_is_not_worth_starting_workers(rasterized: Path, tmp_path: Path, monkeypatch):
    import occflow_data.metrics.evaluate as ev
    import occflow_data.parallel.pool as pool

    gt = list(open_dataset(rasterized, columns=list(GT_COLUMNS)))
    paths = write_submission_files(tmp_path / "sub", _predictions_from(gt, 2), INFO, num_shards=1)
    serial = ev.evaluate_dataset(rasterized, paths, workers=1)

    def no_pool(*args, **kwargs):
        raise AssertionError("a process pool was started for 4 scenarios")

    monkeypatch.setattr(pool, "ProcessPoolExecutor", no_pool)
    many = ev.evaluate_dataset(rasterized, paths, workers=64)
    assert many.to_json() == serial.to_json() and many.num_scored == 4


def _with_manifest_ids(src: Path, dst: Path, change) -> Path:
    """A copy of dataset `src` whose manifest's scenario_id column is changed by `change(ids) -> ids`."""
    import shutil

    from occflow_data.dataset import read_manifest, write_manifest

    shutil.copytree(src, dst)
    rows = read_manifest(dst).to_pylist()
    for row, sid in zip(rows, change([r["scenario_id"] for r in rows])):
        row["scenario_id"] = sid
    write_manifest(dst, rows)
    return dst


def _perfect_submission(rasterized: Path, out: Path) -> list[Path]:
    gt = list(open_dataset(rasterized, columns=list(GT_COLUMNS)))
    preds = [ScenarioPredictionArrays(s["scenario_id"], s["gt_vehicles_observed_occupancy"],
                                      s["gt_vehicles_occluded_occupancy"], s["gt_vehicles_flow"]) for s in gt]
    return write_submission_files(out, preds, INFO, num_shards=1)


def test_manifest_and_shards_that_disagree_are_an_error_for_any_workers(rasterized: Path, tmp_path: Path,
                                                                       monkeypatch):
    import occflow_data.metrics.evaluate as ev

    monkeypatch.setattr(ev, "_CHUNK_LIGHT", 1)  # so 2 workers do start for 4 scenarios
    swapped = _with_manifest_ids(rasterized, tmp_path / "swapped", lambda ids: [ids[1], ids[0], *ids[2:]])
    paths = _perfect_submission(rasterized, tmp_path / "sub")
    assert ev.evaluate_dataset(rasterized, paths, workers=1).metrics["vehicles_observed_iou"] == pytest.approx(1.0)
    messages = set()
    for workers in (1, 2):
        with pytest.raises(ShardError, match="the manifest and the shards disagree") as e:
            ev.evaluate_dataset(swapped, paths, workers=workers)
        messages.add(str(e.value))
    assert len(messages) == 1 and "manifest row 0 names scenario" in messages.pop()
    res = CliRunner().invoke(cli, ["evaluate", "--shards", str(swapped), "--predictions", str(paths[0]),
                                   "--workers", "2"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert [line for line in res.output.splitlines() if "disagree" in line] == res.output.strip().splitlines()[-1:]


def test_a_dataset_listing_a_scenario_twice_is_refused_for_any_workers(rasterized: Path, tmp_path: Path):
    twice = _with_manifest_ids(rasterized, tmp_path / "twice", lambda ids: [ids[0], ids[0], *ids[2:]])
    paths = _perfect_submission(rasterized, tmp_path / "sub")
    for workers in (1, 2):
        with pytest.raises(ShardError, match=r"is in manifest rows 0 and 1: a dataset must hold each scenario once"):
            evaluate_dataset(twice, paths, workers=workers)
