"""Step layouts: the history-only cut, and 91-step windows of a long (training_20s-like, 201-step) scene."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from occflow_data.raster.sample import rasterize_sample
from occflow_data.scenario.steps import (
    has_future, history_only, is_history_only, layout_problem, window_id, window_starts, windows,
)
from occflow_data.scenario.validate import scenario_problems
from occflow_data.schema import get_grid
from occflow_data.schema.ids import SAFE_ID, id_filename
from occflow_data.synth import generate_long_scenario, generate_scenario


@pytest.fixture(scope="module")
def long():
    return generate_long_scenario(seed=4, index=1)


def test_history_only_keeps_steps_0_to_10():
    s = generate_scenario(4, 1)
    h = history_only(s)
    assert (h.num_steps, h.current_time_index) == (11, 10) and is_history_only(h) and not has_future(h)
    assert has_future(s) and not is_history_only(s)
    np.testing.assert_array_equal(h.tracks.x, s.tracks.x[:, :11])
    np.testing.assert_array_equal(h.traffic_lights.states, s.traffic_lights.states[:11])
    np.testing.assert_array_equal(h.timestamps, s.timestamps[:11])
    assert h.tracks.x.base is None  # a copy: the 91-step arrays are not kept alive
    assert scenario_problems(h) == []
    with pytest.raises(ValueError, match="needs current index 10"):
        history_only(dataclasses.replace(s, current_time_index=12))


def test_layout_problem():
    assert layout_problem(91, 10) is None and layout_problem(11, 10) is None
    assert layout_problem(50, 10).endswith("got 50 steps with current index 10")
    assert "--window-stride N" in layout_problem(199, 10) and "--window-stride" not in layout_problem(80, 10)


def test_window_starts():
    assert window_starts(201, 50) == [0, 50, 100]
    assert window_starts(201, 110) == [0, 110]
    assert window_starts(91, 10) == [0] and window_starts(90, 10) == []
    assert window_starts(199, 91) == [0, 91]
    with pytest.raises(ValueError, match="stride must be an integer >= 1"):
        window_starts(201, 0)


def test_windows_of_a_long_scene(long):
    assert long.num_steps == 201
    base = generate_scenario(4, 1)
    got = windows(long, 50)
    assert [start for start, _ in got] == [0, 50, 100]
    ids = [w.scenario_id for _, w in got]
    assert ids == [f"{long.scenario_id}-w000", f"{long.scenario_id}-w050", f"{long.scenario_id}-w100"]
    assert len(set(ids)) == 3 and all(SAFE_ID.fullmatch(i) and id_filename(i) == i for i in ids)
    for start, w in got:
        assert (w.num_steps, w.current_time_index) == (91, 10) and has_future(w)
        # window steps start..start+90: history start..start+9, current start+10, future start+11..start+90
        np.testing.assert_array_equal(w.tracks.x, long.tracks.x[:, start : start + 91])
        np.testing.assert_array_equal(w.tracks.valid[:, 10], long.tracks.valid[:, start + 10])
        np.testing.assert_array_equal(w.traffic_lights.states, long.traffic_lights.states[start : start + 91])
        np.testing.assert_array_equal(w.timestamps, long.timestamps[start : start + 91])
        assert scenario_problems(w) == []
    # The first window is the 91-step scene the long one continues: the same sample, ground truth included.
    g = get_grid("challenge")
    first, ref = rasterize_sample(got[0][1], g), rasterize_sample(base, g)
    assert first["scenario_id"] == window_id(base.scenario_id, 0)
    for k in ref:
        if k != "scenario_id":
            np.testing.assert_array_equal(first[k], ref[k], err_msg=k)
    later = rasterize_sample(got[2][1], g)
    assert not np.array_equal(later["sdc_pose"], first["sdc_pose"])  # the SDC moved on: another scene
    assert later["gt_vehicles_observed_occupancy"].any()
