"""Parity of the numpy metrics with the official Waymo code (values in tests/fixtures/metrics) and their contracts."""

from __future__ import annotations

import numpy as np
import pytest

from occflow_data.metrics import (
    METRIC_NAMES,
    compute_occupancy_flow_metrics,
    compute_per_scenario_metrics,
    compute_waypoint_metrics,
    flow_epe,
    mean_metrics,
    soft_iou,
)

CASE_NAMES = [
    "random_sparse_0", "random_sparse_1", "random_dense", "blobs_0", "blobs_1", "blobs_few", "all_zero_pred",
    "empty_waypoints", "flow_outside", "bucket_edges", "binary_pred", "all_one_truth", "all_empty_truth",
    "out_of_range_pred", "soft_truth", "small_grid_64",
]


def _batch(*scenes: tuple[dict, dict]) -> tuple[dict, dict]:
    true = {k: np.stack([s[0][k] for s in scenes]) for k in scenes[0][0]}
    pred = {k: np.stack([s[1][k] for s in scenes]) for k in scenes[0][1]}
    return true, pred


def test_every_fixture_case_is_tested(official, scenes):
    assert sorted(CASE_NAMES) == sorted(official["cases"]) == sorted(scenes.CASES)
    assert official["names"] == list(METRIC_NAMES)


@pytest.mark.parametrize("name", CASE_NAMES)
def test_matches_official_per_scenario(name, official, scenes, built_scenes):
    case = official["cases"][name]
    true, pred = built_scenes[name]
    assert scenes.scene_digest(true, pred) == case["digest"], "scene generator drifted from the fixture's"
    got = compute_per_scenario_metrics(*_batch((true, pred)))
    assert len(got) == 1
    for n in METRIC_NAMES:
        assert got[0][n] == pytest.approx(case["metrics"][n], abs=1e-5), n
    # Tighter than the target: the AUC/IoU agree to float32 rounding.
    for n in METRIC_NAMES:
        tol = 2e-7 * max(1.0, abs(case["metrics"][n]))
        assert abs(got[0][n] - case["metrics"][n]) <= tol, (n, got[0][n], case["metrics"][n])


@pytest.mark.parametrize("name", CASE_NAMES)
def test_matches_official_per_waypoint(name, official, built_scenes):
    case = official["cases"][name]
    res = compute_waypoint_metrics(*_batch(built_scenes[name]))
    for n in METRIC_NAMES:
        expected = case["waypoints"][n]
        valid = res[n].valid[0]
        assert valid.tolist() == [v is not None for v in expected], n
        for k, v in enumerate(expected):
            if v is not None:
                # within 4 float32 ulps (TensorFlow sums in float32, in its own order)
                assert abs(float(res[n].value[0, k]) - v) <= 4 * np.spacing(np.float32(max(1.0, abs(v)))), (n, k)


def test_skip_rules_of_empty_waypoints(built_scenes):
    res = compute_waypoint_metrics(*_batch(built_scenes["empty_waypoints"]))
    obs = [False, True, True, False, False, True, True, True]
    occ = [False, False, False, False, False, True, True, False]
    flow = [o and p or c and q for o, p, c, q in zip(obs, [True] + obs[:-1], occ, [True] + occ[:-1])]
    assert res["vehicles_observed_auc"].valid[0].tolist() == obs
    assert res["vehicles_occluded_iou"].valid[0].tolist() == occ
    assert flow == [False, False, True, False, False, False, True, True]
    assert res["vehicles_flow_epe"].valid[0].tolist() == flow
    assert res["vehicles_flow_warped_occupancy_auc"].valid[0].tolist() == flow


def test_all_empty_truth_gives_zeros(built_scenes):
    got = compute_occupancy_flow_metrics(*_batch(built_scenes["all_empty_truth"]))
    assert got == {n: 0.0 for n in METRIC_NAMES}


def test_batch_is_the_mean_of_per_scenario_metrics(official, built_scenes):
    names = ["blobs_0", "flow_outside", "empty_waypoints", "random_sparse_0", "bucket_edges"]  # > one chunk of 4
    true, pred = _batch(*(built_scenes[n] for n in names))
    got = compute_occupancy_flow_metrics(true, pred)
    rows = compute_per_scenario_metrics(true, pred)
    assert len(rows) == len(names)
    for n in METRIC_NAMES:
        expected = np.mean([official["cases"][c]["metrics"][n] for c in names])
        assert got[n] == pytest.approx(expected, abs=1e-5)
        assert got[n] == pytest.approx(np.mean([r[n] for r in rows]), abs=1e-12)
    # The official code pools a batch into one curve per waypoint; SPEC §4 asks for the per-scenario mean instead.
    pooled = official["pooled_batches"]["blobs_batch"]
    true, pred = _batch(*(built_scenes[n] for n in pooled["cases"]))
    ours = compute_occupancy_flow_metrics(true, pred)
    assert abs(ours["vehicles_observed_auc"] - pooled["metrics"]["vehicles_observed_auc"]) > 0.05


def test_perfect_prediction():
    true = {
        "observed_occupancy": np.zeros((1, 8, 16, 16), np.float32),
        "occluded_occupancy": np.zeros((1, 8, 16, 16), np.float32),
        "flow_origin_occupancy": np.zeros((1, 8, 16, 16), np.float32),
        "flow": np.zeros((1, 8, 16, 16, 2), np.float32),
    }
    true["observed_occupancy"][:, :, 4:8, 5:9] = 1.0
    true["flow_origin_occupancy"][:, :, 4:8, 6:10] = 1.0  # moved one cell left: backward flow dx = +1
    true["flow"][:, :, 4:8, 5:9, 0] = 1.0
    pred = {k: true[k].copy() for k in ("observed_occupancy", "occluded_occupancy", "flow")}
    got = compute_occupancy_flow_metrics(true, pred)
    assert got == {
        "vehicles_observed_auc": pytest.approx(1.0, abs=1e-7),
        "vehicles_observed_iou": pytest.approx(1.0, abs=1e-7),
        "vehicles_occluded_auc": 0.0,
        "vehicles_occluded_iou": 0.0,
        "vehicles_flow_epe": 0.0,
        "vehicles_flow_warped_occupancy_auc": pytest.approx(1.0, abs=1e-7),
        "vehicles_flow_warped_occupancy_iou": pytest.approx(1.0, abs=1e-7),
    }


def test_soft_iou_and_epe_by_hand():
    t = np.array([[1, 1, 0, 0]], np.float32).reshape(1, 2, 2)
    p = np.array([[0.5, 1.0, 0.5, 0.0]], np.float32).reshape(1, 2, 2)
    # I = 1.5/4, mean(P) = 2/4, mean(T) = 2/4 -> 1.5 / 2.5
    assert soft_iou(t, p)[0] == pytest.approx(0.6, abs=1e-7)
    assert soft_iou(np.zeros((2, 2), np.float32), np.zeros((2, 2), np.float32)) == 0.0
    tf_ = np.zeros((1, 2, 2, 2), np.float32)
    tf_[0, 0, 0] = (3.0, 4.0)
    tf_[0, 1, 1] = (0.0, -1.0)
    pf = np.ones((1, 2, 2, 2), np.float32) * 100.0  # cells without true flow do not count
    pf[0, 0, 0] = (0.0, 0.0)
    pf[0, 1, 1] = (0.0, -1.0)
    assert flow_epe(tf_, pf)[0] == pytest.approx(2.5)
    assert flow_epe(np.zeros((2, 2, 2), np.float32), pf[0]) == 0.0


def test_mean_metrics_of_nothing_is_zero():
    assert mean_metrics([]) == {n: 0.0 for n in METRIC_NAMES}


def test_bad_inputs_raise_naming_the_key(built_scenes):
    true, pred = _batch(built_scenes["small_grid_64"])
    with pytest.raises(ValueError, match=r"pred lacks \['flow'\]"):
        compute_occupancy_flow_metrics(true, {k: v for k, v in pred.items() if k != "flow"})
    with pytest.raises(ValueError, match=r"true\['flow'\] must have shape \(1, 8, 64, 64, 2\)"):
        compute_occupancy_flow_metrics({**true, "flow": true["flow"][..., :1]}, pred)
    with pytest.raises(ValueError, match=r"must have shape \[B, K, H, W\]"):
        compute_occupancy_flow_metrics({k: v[0] for k, v in true.items()}, {k: v[0] for k, v in pred.items()})
    bad = pred["observed_occupancy"].copy()
    bad[0, 3, 1, 1] = np.nan
    with pytest.raises(ValueError, match=r"pred\['observed_occupancy'\] holds non-finite values"):
        compute_occupancy_flow_metrics(true, {**pred, "observed_occupancy": bad})
    with pytest.raises(ValueError, match="true and pred grids differ"):
        compute_occupancy_flow_metrics(true, {k: v[:, :, :32, :32] for k, v in pred.items()})
    with pytest.raises(ValueError, match="unknown metric 'vehicles_foo'"):
        compute_waypoint_metrics(true, pred, names=["vehicles_foo"])


def test_importing_the_metrics_pulls_in_neither_torch_nor_tensorflow():
    import subprocess
    import sys

    code = ("import sys, occflow_data.metrics, occflow_data.cli.evaluate; "
            "print(sorted(m for m in ('torch', 'tensorflow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_scenario_scores_the_same_alone_and_in_any_batch(built_scenes):
    names = ["blobs_0", "empty_waypoints", "flow_outside", "bucket_edges", "all_empty_truth"]
    together = compute_per_scenario_metrics(*_batch(*(built_scenes[n] for n in names)))
    reversed_ = compute_per_scenario_metrics(*_batch(*(built_scenes[n] for n in reversed(names))))
    for i, n in enumerate(names):
        alone = compute_per_scenario_metrics(*_batch(built_scenes[n]))[0]
        assert together[i] == alone == reversed_[len(names) - 1 - i], n  # bit for bit


def test_only_valid_skips_exactly_the_dropped_waypoints(built_scenes):
    true, pred = _batch(built_scenes["empty_waypoints"], built_scenes["blobs_1"])
    everywhere = compute_waypoint_metrics(true, pred)
    kept = compute_waypoint_metrics(true, pred, only_valid=True)
    for n in METRIC_NAMES:
        valid = everywhere[n].valid
        assert (kept[n].valid == valid).all()
        np.testing.assert_array_equal(kept[n].value[valid], everywhere[n].value[valid])
        assert (kept[n].value[~valid] == 0).all(), n
        np.testing.assert_array_equal(kept[n].per_scenario(), everywhere[n].per_scenario())
    # flow metrics dropped at waypoints 0, 1, 3, 4, 5 of empty_waypoints are real numbers when computed anyway
    assert everywhere["vehicles_flow_epe"].value[0, 1] > 0 and not everywhere["vehicles_flow_epe"].valid[0, 1]


def test_non_finite_values_raise_even_in_a_skipped_waypoint(built_scenes):
    true, pred = _batch(built_scenes["empty_waypoints"])
    flow = pred["flow"].copy()
    flow[0, 0, 5, 5, 1] = np.inf  # waypoint 0 has no truth at all: nothing is scored there
    with pytest.raises(ValueError, match=r"pred\['flow'\] holds non-finite values"):
        compute_per_scenario_metrics(true, {**pred, "flow": flow})
    origin = true["flow_origin_occupancy"].copy()
    origin[0, 4, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"true\['flow_origin_occupancy'\] holds non-finite values"):
        compute_per_scenario_metrics({**true, "flow_origin_occupancy": origin}, pred)
    # finite but huge flows are no error: their EPE is infinite, as the official code's
    huge = pred["flow"].copy()
    huge[0, 6] = 3e38
    with np.errstate(over="ignore"):
        got = compute_waypoint_metrics(true, {**pred, "flow": huge})["vehicles_flow_epe"]
    assert np.isinf(got.value[0, 6]) and got.valid[0, 6]


def test_inputs_of_other_dtypes_and_layouts_give_the_same_numbers(built_scenes):
    true, pred = _batch(built_scenes["small_grid_64"])
    want = compute_per_scenario_metrics(true, pred)
    t64 = {k: v.astype(np.float64) for k, v in true.items()}
    p_strided = {k: np.asfortranarray(v) for k, v in pred.items()}
    assert compute_per_scenario_metrics(t64, p_strided) == want


def test_empty_grids_are_rejected():
    z = {k: np.zeros((1, 8, 0, 4) + ((2,) if k == "flow" else ()), np.float32)
         for k in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy", "flow")}
    with pytest.raises(ValueError, match=r"\(H, W > 0\), got \(1, 8, 0, 4\)"):
        compute_per_scenario_metrics(z, {k: z[k] for k in ("observed_occupancy", "occluded_occupancy", "flow")})
    from occflow_data.metrics import pr_auc

    assert pr_auc(np.zeros((2, 0, 3), np.float32), np.zeros((2, 0, 3), np.float32)).tolist() == [0.0, 0.0]


@pytest.mark.parametrize("integral", [False, True])
def test_flow_grounded_curve_on_the_warp_support_equals_the_full_plane(monkeypatch, built_scenes, integral):
    import occflow_data.metrics.warp as warp

    true, pred = _batch(*(built_scenes[n] for n in ("blobs_0", "flow_outside", "empty_waypoints", "random_dense")))
    if integral:  # the gather-only warp of dequantized submissions
        pred = {**pred, "flow": np.round(pred["flow"])}
    got = {}
    for fraction in (0.0, 1.0):  # every cell / only the cells where the warped origin is not +0
        monkeypatch.setattr(warp, "_SPARSE_FRACTION", fraction)
        got[fraction] = compute_waypoint_metrics(true, pred)
    for n in ("vehicles_flow_warped_occupancy_auc", "vehicles_flow_warped_occupancy_iou"):
        dense, sparse = got[0.0][n].value, got[1.0][n].value
        if n.endswith("auc"):
            np.testing.assert_array_equal(sparse, dense)  # same histograms
        else:  # the same float32 terms summed in float64 in another order
            np.testing.assert_allclose(sparse, dense, rtol=2 * np.finfo(np.float32).eps, atol=0)
    assert got[1.0]["vehicles_flow_warped_occupancy_auc"].value.max() > 0.1


def test_the_datasets_ground_truth_keys_go_in_unchanged(built_scenes):
    """A batch with gt_vehicles_* keys (as open_dataset and the torch adapters give) needs no renaming."""
    true, pred = _batch(built_scenes["blobs_0"], built_scenes["flow_outside"])
    batch = {f"gt_vehicles_{k}": v for k, v in true.items()}
    batch["scenario_id"] = ["a", "b"]  # other keys of a batch are ignored
    assert compute_occupancy_flow_metrics(batch, pred) == compute_occupancy_flow_metrics(true, pred)
    with pytest.raises(ValueError, match="true lacks"):
        compute_occupancy_flow_metrics({k: v for k, v in batch.items() if not k.endswith("_flow")}, pred)
