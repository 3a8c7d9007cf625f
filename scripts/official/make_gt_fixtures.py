"""Expected ground truth of the real WOMD sample scenes, computed by Waymo's own code (the parity reference).

Runs ONLY inside the throwaway venv of scripts/official/requirements.txt (TensorFlow 2.13 + waymo-open-dataset);
nothing in occflow imports it. For each sample file it runs occupancy_flow_grids.create_ground_truth_timestep_grids
and create_ground_truth_waypoint_grids with the challenge's OccupancyFlowTaskConfig and saves, per class, the 8
waypoints' observed / occluded / flow-origin occupancy (uint8 0/1 [8, 256, 256]) and flow (float32 [8, 256, 256, 2])
as tests/fixtures/gt/<scenario_id>.npz, keyed like our samples (gt_vehicles_flow, ...).

- tf.Example file: parsed with Waymo's occupancy_flow_data.parse_tf_example, batched to 1, add_sdc_fields.
- Scenario file: parsed with Waymo's scenario_pb2; the tensors the renderer reads (state/{past,current,future}/
  {x,y,z,bbox_yaw,length,width,valid}, state/type, sdc/current/*) are built from it, doubles cast to float32, the
  agents padded with invalid slots to a multiple of 128 as in a tf.Example (TF then evaluates sin/cos on full SIMD
  packets for every element, as it does for tf.Examples).

Usage (from the repo root):
    /work/venvs/waymo-gt/bin/python scripts/official/make_gt_fixtures.py \
        --womd-dir ../shared/data/womd --out tests/fixtures/gt [--repeats 5]
Other files (e.g. synthetic scenes written by `occflow-data synth`) instead of the samples:
    ... make_gt_fixtures.py --example-files A.tfrecord --scenario-files B.tfrecord --out DIR --repeats 0
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import numpy as np
import tensorflow as tf
from waymo_open_dataset.protos import occupancy_flow_metrics_pb2, scenario_pb2
from waymo_open_dataset.utils import occupancy_flow_data, occupancy_flow_grids

SCENARIO_FILE = "motion_data_one_scenario.tfrecord"
EXAMPLE_FILE = "motion_data_one_example.tfrecord"
CLASSES = ("vehicles", "pedestrians", "cyclists")
NUM_PAST, NUM_FUTURE = 10, 80


def challenge_config() -> occupancy_flow_metrics_pb2.OccupancyFlowTaskConfig:
    """The 2022 challenge's task config (as in Waymo's occupancy-flow tutorial)."""
    config = occupancy_flow_metrics_pb2.OccupancyFlowTaskConfig()
    config.num_past_steps = NUM_PAST
    config.num_future_steps = NUM_FUTURE
    config.num_waypoints = 8
    config.cumulative_waypoints = False
    config.normalize_sdc_yaw = True
    config.grid_height_cells = 256
    config.grid_width_cells = 256
    config.sdc_y_in_grid = 192
    config.sdc_x_in_grid = 128
    config.pixels_per_meter = 3.2
    config.agent_points_per_side_length = 48
    config.agent_points_per_side_width = 16
    return config


def inputs_from_tf_example(record: bytes) -> tuple[str, dict[str, tf.Tensor]]:
    """Waymo's own parsing of a tf.Example record, batched to 1, with the sdc/current/* fields."""
    inputs = occupancy_flow_data.parse_tf_example(tf.constant(record))
    inputs = {k: v[tf.newaxis] for k, v in inputs.items()}
    inputs = occupancy_flow_data.add_sdc_fields(inputs)
    example = tf.train.Example.FromString(record)
    scenario_id = example.features.feature["scenario/id"].bytes_list.value[0].decode()
    return scenario_id, inputs


def inputs_from_scenario(record: bytes) -> tuple[str, dict[str, tf.Tensor]]:
    """The renderer's input tensors built from a Scenario proto parsed with Waymo's scenario_pb2."""
    sc = scenario_pb2.Scenario.FromString(record)
    num_agents = len(sc.tracks)
    slots = max(128, -(-num_agents // 128) * 128)
    num_steps = NUM_PAST + 1 + NUM_FUTURE
    fields = {f: np.full((slots, num_steps), -1.0, np.float32) for f in ("x", "y", "z", "bbox_yaw", "length", "width")}
    valid = np.zeros((slots, num_steps), np.int64)
    agent_type = np.full(slots, -1.0, np.float32)
    for i, track in enumerate(sc.tracks):
        agent_type[i] = float(track.object_type)
        for t, st in enumerate(track.states[:num_steps]):
            if not st.valid:
                continue
            valid[i, t] = 1
            for f, v in (("x", st.center_x), ("y", st.center_y), ("z", st.center_z), ("bbox_yaw", st.heading),
                         ("length", st.length), ("width", st.width)):
                fields[f][i, t] = np.float32(v)
    cur = sc.current_time_index
    assert cur == NUM_PAST, cur
    parts = {"past": slice(0, cur), "current": slice(cur, cur + 1), "future": slice(cur + 1, num_steps)}
    inputs: dict[str, tf.Tensor] = {"state/type": tf.constant(agent_type[np.newaxis])}
    for name, sl in parts.items():
        for f, arr in fields.items():
            inputs[f"state/{name}/{f}"] = tf.constant(arr[np.newaxis, :, sl])
        inputs[f"state/{name}/valid"] = tf.constant(valid[np.newaxis, :, sl])
    sdc = sc.sdc_track_index
    for f in ("x", "y", "z", "bbox_yaw"):
        inputs[f"sdc/current/{f}"] = tf.constant(fields[f][np.newaxis, sdc, cur : cur + 1])
    return sc.scenario_id, inputs


def official_ground_truth(inputs: dict[str, tf.Tensor], config) -> occupancy_flow_grids.WaypointGrids:
    """Waymo's ground-truth waypoint grids."""
    timestep_grids = occupancy_flow_grids.create_ground_truth_timestep_grids(inputs=inputs, config=config)
    return occupancy_flow_grids.create_ground_truth_waypoint_grids(timestep_grids=timestep_grids, config=config)


def to_arrays(grids: occupancy_flow_grids.WaypointGrids) -> dict[str, np.ndarray]:
    """[8, 256, 256] uint8 occupancies and [8, 256, 256, 2] float32 flow per class, keyed like our samples."""
    out = {}
    for c in CLASSES:
        g = getattr(grids, c)
        for what, seq in (("observed_occupancy", g.observed_occupancy), ("occluded_occupancy", g.occluded_occupancy),
                          ("flow_origin_occupancy", g.flow_origin_occupancy)):
            a = np.stack([w.numpy()[0, :, :, 0] for w in seq])
            assert set(np.unique(a)) <= {0.0, 1.0}
            out[f"gt_{c}_{what}"] = a.astype(np.uint8)
        out[f"gt_{c}_flow"] = np.stack([w.numpy()[0] for w in g.flow]).astype(np.float32)
    return out


def time_official(inputs, config, repeats: int) -> tuple[list[float], list[float]]:
    """Wall and process CPU times (s) of the official GT for one scene, eager mode, after one warm-up run."""
    official_ground_truth(inputs, config)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        grids = official_ground_truth(inputs, config)
        _ = [w.numpy() for w in grids.vehicles.flow]
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--womd-dir", type=Path, help="the sample files' directory")
    ap.add_argument("--example-files", type=Path, nargs="*", default=[], help="tf.Example TFRecords instead")
    ap.add_argument("--scenario-files", type=Path, nargs="*", default=[], help="Scenario TFRecords instead")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per scene (0: no timing)")
    args = ap.parse_args()
    inputs_of = [(f, inputs_from_tf_example) for f in args.example_files]
    inputs_of += [(f, inputs_from_scenario) for f in args.scenario_files]
    if not inputs_of:
        if args.womd_dir is None:
            ap.error("give --womd-dir or --example-files / --scenario-files")
        inputs_of = [
            (args.womd_dir / EXAMPLE_FILE, inputs_from_tf_example),
            (args.womd_dir / SCENARIO_FILE, inputs_from_scenario),
        ]
    args.out.mkdir(parents=True, exist_ok=True)
    config = challenge_config()
    report = {
        "tensorflow": tf.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "libc": "-".join(platform.libc_ver()),
        "scenes": {},
    }
    for path, make_inputs in inputs_of:
        fname = path.name
        for record in (r.numpy() for r in tf.data.TFRecordDataset(str(path))):
            scenario_id, inputs = make_inputs(record)
            arrays = to_arrays(official_ground_truth(inputs, config))
            np.savez_compressed(args.out / f"{scenario_id}.npz", **arrays)
            if args.repeats <= 0:
                print(scenario_id, fname, "saved")
                continue
            wall, cpu = time_official(inputs, config, args.repeats)
            report["scenes"][scenario_id] = {
                "file": fname,
                "official_gt_wall_seconds_median": statistics.median(wall),
                "official_gt_cpu_seconds_median": statistics.median(cpu),
                "official_gt_wall_seconds_all": wall,
                "nonzero": {k: int(np.count_nonzero(v)) for k, v in arrays.items()},
            }
            print(
                scenario_id,
                fname,
                # benchmarks/rasterize.py parses "<id> <file> official GT <ms> ms/scene".
                f"official GT {statistics.median(wall) * 1e3:.1f} ms/scene (median wall of {args.repeats}),"
                f" {statistics.median(cpu) * 1e3:.0f} ms CPU",
            )
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
