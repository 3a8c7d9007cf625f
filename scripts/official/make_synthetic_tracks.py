"""Agent tracks of a few synthetic scenes, for GT parity tests beyond the two real samples (project venv, not TF).

Generates scenes with occflow's own generator, keeps the `--keep` with the most occluded-vehicle and pedestrian
activity, and writes (a) their tracks (everything the ground truth reads; no map) to an .npz fixture and (b) the
same scenes, map-less, as a Scenario TFRecord for scripts/official/make_gt_fixtures.py to run Waymo's code on:

    .venv/bin/python scripts/official/make_synthetic_tracks.py --out tests/fixtures/gt/synthetic_tracks.npz \\
        --tfrecord /tmp/gt_synthetic.tfrecord
    /work/venvs/waymo-gt/bin/python scripts/official/make_gt_fixtures.py \\
        --scenario-files /tmp/gt_synthetic.tfrecord --out tests/fixtures/gt/synthetic --repeats 0
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from occflow_data.raster.ground_truth import compute_ground_truth
from occflow_data.scenario import MapElements, TrafficLights
from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

TRACK_FIELDS = ("x", "y", "length", "width", "heading", "valid")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tfrecord", type=Path, required=True)
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--keep", type=int, default=3)
    args = ap.parse_args()
    scenes = generate_scenarios(args.scenes, seed=args.seed)

    def activity(s) -> int:
        gt = compute_ground_truth(s, ("pedestrians", "cyclists"))
        return int(gt["gt_vehicles_occluded_occupancy"].sum() + gt["gt_pedestrians_observed_occupancy"].sum())

    kept = sorted(scenes, key=activity, reverse=True)[: args.keep]
    kept = [replace(s, map=MapElements.empty(), traffic_lights=TrafficLights.empty(s.num_steps)) for s in kept]
    arrays = {}
    for s in kept:
        t = s.tracks
        for f in TRACK_FIELDS:
            a = getattr(t, f)
            arrays[f"{s.scenario_id}/{f}"] = a.astype(np.float32) if a.dtype == np.float64 else a
        arrays[f"{s.scenario_id}/object_types"] = t.object_types
        arrays[f"{s.scenario_id}/sdc_index"] = np.int64(s.sdc_index)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    # x, y go through float32 in the fixture; the record gets the same values, so both sides see identical inputs.
    as_stored = [
        replace(s, tracks=replace(s.tracks, x=s.tracks.x.astype(np.float32).astype(np.float64),
                                  y=s.tracks.y.astype(np.float32).astype(np.float64)))
        for s in kept
    ]
    write_scenario_tfrecord(args.tfrecord, as_stored)
    print("kept", [s.scenario_id for s in kept], "->", args.out, "and", args.tfrecord)


if __name__ == "__main__":
    main()
