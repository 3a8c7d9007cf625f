"""Argoverse 2 samples against what the parquet says, computed here independently of the rasterizer.

The reference reads the parquet with pyarrow, finds each track's pose at every waypoint time by interpolating its
rows in time, puts a box of the AV2 default size there (vehicle 4 x 2 m, bus 12 x 2.55 m), samples it on the
challenge's 48 x 16 points in float64 and rounds to cells. The rasterizer works in float32 (the challenge's order
of operations), so a point on a cell border may round the other way: the comparison allows a few cells.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from occflow_data.raster.sample import rasterize_sample
from occflow_data.readers.av2 import read_scenario, scenario_files
from occflow_data.schema import channels as ch
from occflow_data.schema.grids import get_grid

SIZES = {"vehicle": (4.0, 2.0), "bus": (12.0, 2.55)}  # the vehicles class; av2-api / EU 96/53/EC sizes
INPUT_SIZES = {**SIZES, "motorcyclist": (2.0, 0.7), "cyclist": (2.0, 0.7), "pedestrian": (0.95, 0.8)}
CURRENT, STEPS_PER_WAYPOINT, WAYPOINTS = 49, 10, 6
INPUT_STEPS = range(39, 50)


def _tracks(parquet: Path) -> dict[str, dict]:
    t = pq.read_table(parquet).to_pydict()
    out: dict[str, dict] = {}
    for i, tid in enumerate(t["track_id"]):
        tr = out.setdefault(tid, {"type": t["object_type"][i], "rows": {}})
        tr["rows"][t["timestep"][i]] = (t["position_x"][i], t["position_y"][i], t["heading"][i])
    return out


def _pose(track: dict, time_s: float):
    """(x, y, heading) at `time_s` (seconds from step 0), interpolated between the rows around it; None if a row
    is missing there."""
    step = time_s * 10.0
    lo, hi = int(np.floor(step + 1e-9)), int(np.ceil(step - 1e-9))
    if lo not in track["rows"] or hi not in track["rows"]:
        return None
    a, b = np.array(track["rows"][lo]), np.array(track["rows"][hi])
    w = step - lo
    return tuple(a + w * (b - a)) if hi != lo else tuple(a)


def _frame(tracks: dict):
    x0, y0, yaw = tracks["AV"]["rows"][CURRENT]
    a = np.pi / 2 - yaw
    c, s = np.cos(a), np.sin(a)
    return lambda x, y: (c * (x - x0) - s * (y - y0), s * (x - x0) + c * (y - y0)), a


def _box_cells(pose, size, frame) -> tuple[np.ndarray, np.ndarray]:
    to_sdc, a = frame
    (x, y), yaw = to_sdc(pose[0], pose[1]), pose[2] + a
    u = np.repeat(np.linspace(-0.5, 0.5, 48), 16)
    v = np.tile(np.linspace(-0.5, 0.5, 16), 48)
    length, width = size
    px = np.cos(yaw) * length * u - np.sin(yaw) * width * v + x
    py = np.sin(yaw) * length * u + np.cos(yaw) * width * v + y
    return np.rint(px * 3.2).astype(int) + 128, np.rint(-py * 3.2).astype(int) + 192


def reference_ground_truth(parquet: Path) -> dict[str, np.ndarray]:
    tracks = _tracks(parquet)
    frame = _frame(tracks)
    obs, occ, origin = (np.zeros((WAYPOINTS, 256, 256), bool) for _ in range(3))
    flow_sum, flow_n = np.zeros((WAYPOINTS, 256, 256, 2)), np.zeros((WAYPOINTS, 256, 256))
    for track in tracks.values():
        if track["type"] not in SIZES:
            continue
        observed = any(s in track["rows"] for s in INPUT_STEPS)
        for k in range(WAYPOINTS + 1):  # k = 0: the current step (flow origin of waypoint 0)
            t = (CURRENT + STEPS_PER_WAYPOINT * k) / 10.0
            pose = _pose(track, t)
            if pose is None:
                continue
            col, row = _box_cells(pose, SIZES[track["type"]], frame)
            inside = (col >= 0) & (col < 256) & (row >= 0) & (row < 256)
            if k < WAYPOINTS:
                origin[k, row[inside], col[inside]] = True
            if k == 0:
                continue
            (obs if observed else occ)[k - 1, row[inside], col[inside]] = True
            before = _pose(track, t - 1.0)
            if before is None:
                continue
            col0, row0 = _box_cells(before, SIZES[track["type"]], frame)
            np.add.at(flow_sum[k - 1], (row[inside], col[inside]),
                      np.stack([col0 - col, row0 - row], -1)[inside])
            np.add.at(flow_n[k - 1], (row[inside], col[inside]), 1)
    flow = np.where(flow_n[..., None] > 0, flow_sum / np.maximum(flow_n, 1)[..., None], 0.0)
    return {"observed_occupancy": obs, "occluded_occupancy": occ, "flow_origin_occupancy": origin, "flow": flow}


def _check_ground_truth(directory: Path) -> None:
    sample = rasterize_sample(read_scenario(directory), get_grid("av2"))
    want = reference_ground_truth(scenario_files(directory)[0])
    assert sample["gt_vehicles_observed_occupancy"].shape == (6, 256, 256)
    for key in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy"):
        got = sample[f"gt_vehicles_{key}"] > 0
        for k in range(WAYPOINTS):  # every waypoint: the same cells, up to a few on box borders
            differ = int((got[k] != want[key][k]).sum())
            assert differ <= max(3, 0.005 * want[key][k].sum()), (key, k, differ, int(want[key][k].sum()))
    flow = sample["gt_vehicles_flow"]
    both = (np.abs(flow).sum(-1) > 0) & (np.abs(want["flow"]).sum(-1) > 0)
    assert both.sum() > 0.9 * (np.abs(want["flow"]).sum(-1) > 0).sum()
    assert np.abs(flow[both] - want["flow"][both]).mean() < 0.02


def test_ground_truth_of_the_real_scenario_at_every_waypoint(av2_scenario_dir: Path):
    _check_ground_truth(av2_scenario_dir)


def test_ground_truth_of_synthetic_scenes_at_every_waypoint(av2_synth):
    for d in av2_synth["train"]:
        _check_ground_truth(d)
    # the synthetic scenes do hold occluded vehicles (seen only after the current step)
    assert any(reference_ground_truth(scenario_files(d)[0])["occluded_occupancy"].any() for d in av2_synth["train"])


def _check_current_occupancy(directory: Path, grid: str) -> None:
    """The inputs' occupancy at the current step (channel t10) against the parquet's positions: every agent's box
    centre is occupied, and the occupied pixels are the union of the default-size boxes (up to edge pixels)."""
    g = get_grid(grid)
    x = rasterize_sample(read_scenario(directory), g)["input_2d"]
    tracks = _tracks(scenario_files(directory)[0])
    to_sdc, a = _frame(tracks)
    xs, ys = g.pixel_centers_m()
    px, py = np.meshgrid(xs, ys)
    want = {"vehicle": np.zeros(px.shape, bool), "other": np.zeros(px.shape, bool)}
    for track in tracks.values():
        if track["type"] not in INPUT_SIZES or CURRENT not in track["rows"]:
            continue
        x0, y0, yaw = track["rows"][CURRENT]
        (cx, cy), yaw = to_sdc(x0, y0), yaw + a
        length, width = INPUT_SIZES[track["type"]]
        along = (px - cx) * np.cos(yaw) + (py - cy) * np.sin(yaw)
        across = -(px - cx) * np.sin(yaw) + (py - cy) * np.cos(yaw)
        inside = (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)
        want["vehicle" if track["type"] in SIZES else "other"] |= inside
        c, r = np.argmin(np.abs(xs - cx)), np.argmin(np.abs(ys - cy))
        if 0 < c < len(xs) - 1 and 0 < r < len(ys) - 1:
            channel = ch.VEHICLE_OCCUPANCY if track["type"] in SIZES else ch.PED_CYCLIST_OCCUPANCY
            assert x[channel.stop - 1, r, c] == 1.0, (track["type"], cx, cy)
    for key, channel in (("vehicle", ch.VEHICLE_OCCUPANCY), ("other", ch.PED_CYCLIST_OCCUPANCY)):
        got = x[channel.stop - 1] > 0
        assert want[key].sum() > 0
        iou = (got & want[key]).sum() / (got | want[key]).sum()
        assert iou > 0.85, (key, iou)


def test_current_occupancy_of_the_real_scenario(av2_scenario_dir: Path):
    _check_current_occupancy(av2_scenario_dir, "av2-paper")


def test_current_occupancy_of_synthetic_scenes(av2_synth):
    for d in av2_synth["train"][:2]:
        _check_current_occupancy(d, "av2")


@pytest.mark.parametrize("grid", ["av2", "av2-paper"])
def test_the_scene_cut_at_step_49_gives_the_full_scenes_inputs_bit_for_bit(av2_synth, grid):
    g = get_grid(grid)
    for full_dir, cut_dir in zip(av2_synth["train"], av2_synth["test"]):
        full, cut = rasterize_sample(read_scenario(full_dir), g), rasterize_sample(read_scenario(cut_dir), g)
        assert not any(k.startswith("gt_") for k in cut) and any(k.startswith("gt_") for k in full)
        for key in ("sdc_pose", "input_2d", "input_3d_coords", "input_3d_feats"):
            assert np.array_equal(full[key], cut[key]), key


def test_channels_av2_cannot_fill_stay_zero(av2_scenario_dir: Path):
    from occflow_data.schema.av2 import unfilled_input_2d_channels

    x = rasterize_sample(read_scenario(av2_scenario_dir), get_grid("av2"))["input_2d"]
    names = unfilled_input_2d_channels()
    assert {"z_t10", "height", "road_stop_sign", "traffic_light_go"} <= set(names)
    for name in names:
        assert not x[ch.INPUT_2D_CHANNELS.index(name)].any(), name
    filled = ("road_lane_surface_street", "road_road_edge_boundary", "road_crosswalk", "lane_direction_cos",
              "width")
    for name in filled:
        assert x[ch.INPUT_2D_CHANNELS.index(name)].any(), name
