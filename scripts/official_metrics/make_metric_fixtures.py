"""Expected occupancy-flow metric values from the official Waymo code, for tests/fixtures/metrics/.

Runs ONLY in the throwaway venv of scripts/official_metrics/README.md (TensorFlow 2.13, Keras 2.13,
waymo-open-dataset-tf-2-11-0==1.6.1, tensorflow-graphics 2021.12.3, tensorflow-addons 0.21.0); never imported by the
project. It rebuilds every scene of tests/occflow_testing/metric_scenes.py (integer-hash generators, identical across
numpy versions), scores each one alone (batch of 1) with
`waymo_open_dataset.utils.occupancy_flow_metrics.compute_occupancy_flow_metrics`, records the per-waypoint values of
the same module's private helpers (same skip rules) and a digest of its `_flow_warp` output, and scores the
POOLED_BATCHES as one batch to document how the official code aggregates a batch.

    /work/venvs/waymo-metrics/bin/python scripts/official_metrics/make_metric_fixtures.py \
        --out tests/fixtures/metrics/official_metrics.json
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import sys
from pathlib import Path

import numpy as np
import tensorflow as tf
from waymo_open_dataset.protos import occupancy_flow_metrics_pb2
from waymo_open_dataset.utils import occupancy_flow_grids, occupancy_flow_metrics

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))
from occflow_testing import metric_scenes as scenes  # noqa: E402

NAMES = (
    "vehicles_observed_auc",
    "vehicles_observed_iou",
    "vehicles_occluded_auc",
    "vehicles_occluded_iou",
    "vehicles_flow_epe",
    "vehicles_flow_warped_occupancy_auc",
    "vehicles_flow_warped_occupancy_iou",
)


def _waypoint_grids(batch: list[dict[str, np.ndarray]], with_origin: bool) -> occupancy_flow_grids.WaypointGrids:
    """[B, 8, H, W(, 2)] arrays -> the official per-waypoint lists of [B, H, W, 1|2] tensors."""
    wp = occupancy_flow_grids.WaypointGrids()
    stack = {k: np.stack([d[k] for d in batch]) for k in batch[0]}
    for k in range(scenes.NUM_WAYPOINTS):
        wp.vehicles.observed_occupancy.append(tf.constant(stack["observed_occupancy"][:, k, :, :, None]))
        wp.vehicles.occluded_occupancy.append(tf.constant(stack["occluded_occupancy"][:, k, :, :, None]))
        wp.vehicles.flow.append(tf.constant(stack["flow"][:, k]))
        if with_origin:
            wp.vehicles.flow_origin_occupancy.append(tf.constant(stack["flow_origin_occupancy"][:, k, :, :, None]))
    return wp


def _config(h: int, w: int) -> occupancy_flow_metrics_pb2.OccupancyFlowTaskConfig:
    return occupancy_flow_metrics_pb2.OccupancyFlowTaskConfig(num_waypoints=scenes.NUM_WAYPOINTS,
                                                              grid_height_cells=h, grid_width_cells=w)


def official_means(trues: list[dict], preds: list[dict]) -> dict[str, float]:
    """One call of the official compute_occupancy_flow_metrics on the batch."""
    h, w = trues[0]["observed_occupancy"].shape[1:]
    m = occupancy_flow_metrics.compute_occupancy_flow_metrics(
        config=_config(h, w), true_waypoints=_waypoint_grids(trues, True), pred_waypoints=_waypoint_grids(preds, False))
    return {n: float(getattr(m, n)) for n in NAMES}


def official_warp_digest(true: dict, pred: dict) -> str:
    """sha256 of the official `_flow_warp` output as float32 [8, H, W] C-order bytes."""
    h, w = true["observed_occupancy"].shape[1:]
    warped = occupancy_flow_metrics._flow_warp(config=_config(h, w), true_waypoints=_waypoint_grids([true], True),
                                               pred_waypoints=_waypoint_grids([pred], False))
    arr = np.stack([x.numpy()[0, :, :, 0] for x in warped]).astype(np.float32)
    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()


def official_waypoints(true: dict, pred: dict) -> dict[str, list[float | None]]:
    """Per-waypoint values of the official private helpers, None where the official skip rule skips."""
    h, w = true["observed_occupancy"].shape[1:]
    cfg = _config(h, w)
    tw, pw = _waypoint_grids([true], True), _waypoint_grids([pred], False)
    warped = occupancy_flow_metrics._flow_warp(config=cfg, true_waypoints=tw, pred_waypoints=pw)
    out = {n: [None] * scenes.NUM_WAYPOINTS for n in NAMES}
    has_obs, has_occ = {-1: True}, {-1: True}
    for k in range(scenes.NUM_WAYPOINTS):
        t_obs, p_obs = tw.vehicles.observed_occupancy[k], pw.vehicles.observed_occupancy[k]
        t_occ, p_occ = tw.vehicles.occluded_occupancy[k], pw.vehicles.occluded_occupancy[k]
        has_obs[k] = bool(tf.reduce_max(t_obs) > 0)
        has_occ[k] = bool(tf.reduce_max(t_occ) > 0)
        if has_obs[k]:
            out["vehicles_observed_auc"][k] = float(occupancy_flow_metrics._compute_occupancy_auc(t_obs, p_obs))
            out["vehicles_observed_iou"][k] = float(occupancy_flow_metrics._compute_occupancy_soft_iou(t_obs, p_obs))
        if has_occ[k]:
            out["vehicles_occluded_auc"][k] = float(occupancy_flow_metrics._compute_occupancy_auc(t_occ, p_occ))
            out["vehicles_occluded_iou"][k] = float(occupancy_flow_metrics._compute_occupancy_soft_iou(t_occ, p_occ))
        if (has_obs[k] and has_obs[k - 1]) or (has_occ[k] and has_occ[k - 1]):
            out["vehicles_flow_epe"][k] = float(
                occupancy_flow_metrics._compute_flow_epe(tw.vehicles.flow[k], pw.vehicles.flow[k]))
            t_all = tf.clip_by_value(t_obs + t_occ, 0, 1)
            grounded = tf.clip_by_value(p_obs + p_occ, 0, 1) * warped[k]
            out["vehicles_flow_warped_occupancy_auc"][k] = float(
                occupancy_flow_metrics._compute_occupancy_auc(t_all, grounded))
            out["vehicles_flow_warped_occupancy_iou"][k] = float(
                occupancy_flow_metrics._compute_occupancy_soft_iou(t_all, grounded))
    return out


def _versions() -> dict[str, str]:
    pkgs = ("tensorflow-cpu", "keras", "waymo-open-dataset-tf-2-11-0", "tensorflow-graphics", "tensorflow-addons",
            "numpy", "protobuf")
    return {p: importlib.metadata.version(p) for p in pkgs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()

    cases = {}
    built = {}
    for name in scenes.CASES:
        true, pred = scenes.make_scene(name)
        built[name] = (true, pred)
        means = official_means([true], [pred])
        cases[name] = {
            "digest": scenes.scene_digest(true, pred),
            "shape": list(true["observed_occupancy"].shape),
            "metrics": means,
            "waypoints": official_waypoints(true, pred),
            "warp_sha256": official_warp_digest(true, pred),
        }
        print(name, json.dumps(means))
    pooled = {}
    for name, members in scenes.POOLED_BATCHES.items():
        means = official_means([built[m][0] for m in members], [built[m][1] for m in members])
        pooled[name] = {"cases": list(members), "metrics": means}
        print(name, "(pooled)", json.dumps(means))
    doc = {
        "about": "Official occupancy-flow metrics of the scenes in scenes.py; made by "
                 "scripts/official_metrics/make_metric_fixtures.py (see README.md).",
        "versions": _versions(),
        "names": list(NAMES),
        "cases": cases,
        "pooled_batches": pooled,
    }
    args.out.write_text(json.dumps(doc, indent=1, sort_keys=False) + "\n")


if __name__ == "__main__":
    main()
