"""Input-only samples: a test-split record (cut from the real records, both formats) gives exactly the inputs of
the full record, at both grid presets, and no ground truth; no input reads a step after the current one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import raster_metadata, rasterize_sample
from occflow_data.readers import iter_records, read_scenarios
from occflow_data.readers.tfrecord import TFRecordWriter
from occflow_data.scenario.steps import history_only
from occflow_data.schema import check_sample, get_grid, has_ground_truth
from occflow_data.synth import example_record_to_test_split, scenario_record_to_test_split

INPUT_KEYS = ("scenario_id", "sdc_pose", "input_2d", "input_3d_coords", "input_3d_feats")
CUT = {"scenario": scenario_record_to_test_split, "tf_example": example_record_to_test_split}


def _bits(a) -> bytes:
    return a if isinstance(a, str) else np.ascontiguousarray(a).tobytes() + str((a.dtype, a.shape)).encode()


@pytest.fixture(scope="module")
def pairs(scenario_file: Path, example_file: Path, tmp_path_factory) -> dict:
    """format -> (full scene, test-split scene), each read from a real TFRecord file."""
    out = {}
    tmp = tmp_path_factory.mktemp("testsplit")
    for fmt, src in (("scenario", scenario_file), ("tf_example", example_file)):
        path = tmp / f"testing_{fmt}.tfrecord"
        with TFRecordWriter(path) as w:
            w.write(CUT[fmt](next(iter_records(src)).data))
        (full,), (test,) = read_scenarios(src), read_scenarios(path)
        assert (full.num_steps, test.num_steps) == (91, 11)
        out[fmt] = full, test
    return out


@pytest.mark.parametrize("grid", ["paper", "challenge"])
@pytest.mark.parametrize("fmt", ["scenario", "tf_example"])
def test_test_split_inputs_are_bit_identical_to_the_full_record(pairs, fmt, grid):
    full, test = pairs[fmt]
    g = get_grid(grid)
    want, got = rasterize_sample(full, g), rasterize_sample(test, g)
    assert sorted(got) == sorted(INPUT_KEYS)  # no ground-truth key at all
    assert has_ground_truth(want) and not has_ground_truth(got)
    for key in INPUT_KEYS:
        assert _bits(got[key]) == _bits(want[key]), key
    assert got["input_3d_coords"].shape[0] > 1000 and np.count_nonzero(got["input_2d"]) > 10000  # a real scene
    check_sample(got, g, ())
    with pytest.raises(ValueError, match="lacks keys"):
        check_sample(got, g)


def _scrambled_future(s, rng: np.random.Generator):
    """`s` with everything after the current step replaced by noise (positions, sizes, validity, lights)."""
    cur = s.current_time_index
    tr = s.tracks
    arrays = {}
    for f in dataclasses.fields(tr):
        a = getattr(tr, f.name).copy()
        if a.ndim == 2:
            fut = a[:, cur + 1 :]
            if a.dtype == np.bool_:
                fut[...] = rng.random(fut.shape) < 0.5
            else:
                fut[...] = (rng.normal(0, 30, fut.shape) + a[:, cur : cur + 1]).astype(a.dtype)
        arrays[f.name] = a
    tl = s.traffic_lights
    lights = type(tl)(lane_ids=tl.lane_ids.copy(), states=tl.states.copy(), stop_points=tl.stop_points.copy(),
                      valid=tl.valid.copy())
    lights.states[cur + 1 :] = rng.integers(0, 9, lights.states[cur + 1 :].shape)
    lights.valid[cur + 1 :] = rng.random(lights.valid[cur + 1 :].shape) < 0.5
    return dataclasses.replace(s, tracks=type(tr)(**arrays), traffic_lights=lights)


@pytest.mark.parametrize("fmt", ["scenario", "tf_example"])
def test_no_input_reads_a_step_after_the_current_one(pairs, fmt):
    full, _ = pairs[fmt]
    g = get_grid("challenge")
    noisy = _scrambled_future(full, np.random.default_rng(7))
    assert not np.array_equal(noisy.tracks.x, full.tracks.x)
    want, got = rasterize_sample(full, g), rasterize_sample(noisy, g)
    for key in INPUT_KEYS:
        assert _bits(got[key]) == _bits(want[key]), key
    assert any(not np.array_equal(got[k], want[k]) for k in got if k.startswith("gt_"))  # the future did change
    cut = rasterize_sample(history_only(noisy), g)
    assert all(_bits(cut[k]) == _bits(want[k]) for k in INPUT_KEYS)


def test_metadata_of_an_input_only_dataset():
    g = get_grid("challenge")
    meta = raster_metadata(g, RasterConfig(gt_classes=("vehicles", "cyclists")), ground_truth=False)
    assert meta["has_ground_truth"] is False
    assert sorted(meta["keys"]) == sorted(INPUT_KEYS)
    full = raster_metadata(g, RasterConfig())
    assert full["has_ground_truth"] is True and "gt_vehicles_flow" in full["keys"]
