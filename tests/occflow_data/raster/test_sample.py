"""rasterize_sample: the SPEC §5 keys, determinism, format independence of agent channels, and its metadata."""

from __future__ import annotations

import json

import numpy as np
import pytest
from occflow_testing.builders import sdc_only

from occflow_data.raster import RasterConfig, raster_metadata, rasterize_sample
from occflow_data.raster.ground_truth import compute_ground_truth
from occflow_data.readers.womd import read_scenarios
from occflow_data.schema import CHALLENGE, INPUT_2D_CHANNELS, PAPER, SCHEMA_VERSION, check_sample
from occflow_data.schema import channels as ch


@pytest.mark.parametrize("grid", [CHALLENGE, PAPER])
def test_real_scene_sample_follows_the_schema_and_is_bit_identical(scenario_file, grid):
    s = read_scenarios(scenario_file)[0]
    a = rasterize_sample(s, grid)
    check_sample(a, grid)
    assert a["scenario_id"] == "637f20cafde22ff8"
    np.testing.assert_array_equal(a["sdc_pose"], s.sdc_pose())
    gt = compute_ground_truth(s)
    for k, v in gt.items():
        np.testing.assert_array_equal(a[k], v)
    b = rasterize_sample(s, grid)
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k


def test_example_format_sample(example_file):
    s = read_scenarios(example_file)[0]
    x = rasterize_sample(s, CHALLENGE)
    check_sample(x, CHALLENGE)
    assert x["scenario_id"] == "a3bb37c25ce56418"
    assert x["input_2d"][ch.VEHICLE_OCCUPANCY.start + 10, 192, 128] == 1.0  # the SDC
    assert x["input_2d"][ch.ROAD_ALL].sum() > 1000


def test_both_record_formats_give_identical_agent_rasters(tmp_path):
    from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord

    scenes = generate_scenarios(2, seed=11)
    write_scenario_tfrecord(tmp_path / "s.tfrecord", scenes)
    write_example_tfrecord(tmp_path / "e.tfrecord", scenes)
    from_proto = read_scenarios(tmp_path / "s.tfrecord")
    from_example = read_scenarios(tmp_path / "e.tfrecord")
    agents = slice(0, ch.ROAD_ALL)
    for p, e in zip(from_proto, from_example):
        a, b = rasterize_sample(p, PAPER), rasterize_sample(e, PAPER)
        assert a["input_2d"][agents].any()
        np.testing.assert_array_equal(a["input_2d"][agents], b["input_2d"][agents])
        for k in a:
            if k.startswith("gt_"):
                np.testing.assert_array_equal(a[k], b[k])
        for sample_a, sample_b in ((a, b),):
            va = sample_a["input_3d_coords"][sample_a["input_3d_feats"][:, :3].any(1)]
            vb = sample_b["input_3d_coords"][sample_b["input_3d_feats"][:, :3].any(1)]
            np.testing.assert_array_equal(va, vb)


def test_config_switches_inputs_off_and_adds_classes():
    s = sdc_only()
    x = rasterize_sample(s, CHALLENGE, RasterConfig(with_input_2d=False, gt_classes=("vehicles", "pedestrians")))
    assert "input_2d" not in x and x["input_3d_coords"].shape == (11 * 15 * 7, 3)
    assert "gt_pedestrians_flow" in x and x["gt_vehicles_observed_occupancy"].shape == (8, 256, 256)
    y = rasterize_sample(s, CHALLENGE, RasterConfig(with_input_3d=False))
    assert "input_3d_coords" not in y and y["input_2d"].shape == (98, 256, 256)


def test_raster_metadata_names_every_channel_and_grid_number():
    meta = json.loads(json.dumps(raster_metadata(PAPER, RasterConfig())))
    assert meta["schema_version"] == SCHEMA_VERSION
    assert meta["input_2d_channels"] == list(INPUT_2D_CHANNELS) and len(meta["input_2d_channels"]) == 98
    assert meta["input_2d_channels"][ch.LANE_DIR_SIN] == "lane_direction_sin"
    assert meta["grid"]["input_size"] == 768 and meta["grid"]["pixels_per_meter"] == 6.4
    assert meta["raster_config"]["line_width_m"] == 0.3
    assert meta["keys"]["input_2d"] == {"dtype": "float32", "shape": [98, 768, 768]}
    assert meta["keys"]["input_3d_coords"] == {"dtype": "int32", "shape": [-1, 3]}
