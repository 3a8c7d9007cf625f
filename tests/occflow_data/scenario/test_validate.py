"""validate_scenario: each broken invariant gives its own precise reason, with file and record."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from occflow_data.errors import ScenarioValidationError
from occflow_data.scenario import SourceRef
from occflow_data.scenario.validate import scenario_problems, validate_scenario
from occflow_data.synth import generate_scenario


@pytest.fixture(scope="module")
def good():
    s = generate_scenario(seed=11, index=0)
    return dataclasses.replace(s, source=SourceRef("/data/x.tfrecord", 4, 1234, "scenario"))


def _tracks(s, **arrays):
    return dataclasses.replace(s, tracks=dataclasses.replace(s.tracks, **arrays))


def test_good_scenario_passes(good):
    assert scenario_problems(good) == []
    validate_scenario(good)


def test_error_names_file_record_and_offset(good):
    bad = dataclasses.replace(good, sdc_index=-1)
    with pytest.raises(ScenarioValidationError) as e:
        validate_scenario(bad)
    assert (e.value.path, e.value.record, e.value.offset) == ("/data/x.tfrecord", 4, 1234)
    assert e.value.reason == f"scenario {good.scenario_id!r}: no SDC: sdc_track_index is missing"
    assert str(e.value).startswith("/data/x.tfrecord, record 4, byte offset 1234: scenario")


def test_sdc_out_of_range(good):
    bad = dataclasses.replace(good, sdc_index=good.tracks.num_objects)
    assert scenario_problems(bad) == [
        f"no SDC: sdc_track_index {good.tracks.num_objects} is out of range for {good.tracks.num_objects} tracks"
    ]


def test_sdc_invalid_at_current_step(good):
    valid = good.tracks.valid.copy()
    valid[good.sdc_index, 10] = False
    sdc_id = int(good.tracks.ids[good.sdc_index])
    assert scenario_problems(_tracks(good, valid=valid)) == [
        f"SDC (track {good.sdc_index}, id {sdc_id}) is not valid at the current step 10"
    ]


def _cut(s, t):
    tracks = {f.name: getattr(s.tracks, f.name) for f in dataclasses.fields(s.tracks)}
    lights = {f.name: getattr(s.traffic_lights, f.name)[:t] for f in dataclasses.fields(s.traffic_lights)}
    return dataclasses.replace(
        s,
        timestamps=s.timestamps[:t],
        tracks=type(s.tracks)(**{k: v[:, :t] if v.ndim == 2 else v for k, v in tracks.items()}),
        traffic_lights=type(s.traffic_lights)(**lights),
    )


def test_wrong_number_of_steps(good):
    expected = "expected 91 steps (training, validation) or 11 steps (test split) with current index 10"
    assert scenario_problems(_cut(good, 80)) == [f"{expected}, got 80 steps with current index 10"]
    moved = dataclasses.replace(good, current_time_index=11)
    assert f"{expected}, got 91 steps with current index 11" in scenario_problems(moved)


def test_history_only_scene_is_valid(good):
    assert scenario_problems(_cut(good, 11)) == []


def test_long_scene_reason_names_the_window_option(good):
    from occflow_data.scenario.steps import windows

    long = dataclasses.replace(good, timestamps=np.arange(201) / 10.0, tracks=type(good.tracks)(**{
        f.name: np.concatenate([getattr(good.tracks, f.name)] * 3, axis=1)[:, :201]
        if getattr(good.tracks, f.name).ndim == 2 else getattr(good.tracks, f.name)
        for f in dataclasses.fields(good.tracks)}),
        traffic_lights=type(good.traffic_lights).empty(201))
    (problem,) = scenario_problems(long)
    assert problem == ("expected 91 steps (training, validation) or 11 steps (test split) with current index 10, "
                       "got 201 steps with current index 10; a longer scene (training_20s has about 200 steps) is "
                       "rasterized as 91-step windows with `occflow-data rasterize --window-stride N`")
    assert [scenario_problems(w) for _, w in windows(long, 91)] == [[], []]


def test_non_finite_values_in_valid_states(good):
    tr = good.tracks
    a = int(np.flatnonzero(tr.valid[:, 30])[0])
    x, h = tr.x.copy(), tr.heading.copy()
    x[a, 30] = np.nan
    h[a, 30:33] = np.inf
    assert scenario_problems(_tracks(good, x=x, heading=h)) == [
        f"non-finite x in a valid state: track {a} (id {int(tr.ids[a])}) step 30",
        f"non-finite heading in a valid state: track {a} (id {int(tr.ids[a])}) step 30 and 2 more",
    ]
    # Non-finite numbers where the state is invalid do not matter.
    i, t = np.argwhere(~tr.valid)[0]
    x = tr.x.copy()
    x[i, t] = np.nan
    assert scenario_problems(_tracks(good, x=x)) == []


def test_no_agents(good):
    empty = dataclasses.replace(good, tracks=good.tracks.select(np.zeros(good.tracks.num_objects, bool)),
                                sdc_index=-1, tracks_to_predict=np.zeros(0, np.int64),
                                difficulty=np.zeros(0, np.int8))
    assert scenario_problems(empty) == ["no agents: the scenario has no tracks", "no SDC: sdc_track_index is missing"]


def test_several_problems_are_all_reported(good):
    pts = good.map.points.copy()
    pts[5, 1] = np.nan
    bad = dataclasses.replace(good, map=dataclasses.replace(good.map, points=pts), sdc_index=-1,
                              tracks_to_predict=np.array([999], np.int64), difficulty=np.array([1], np.int8))
    e = int(good.map.point_element[5])
    with pytest.raises(ScenarioValidationError) as err:
        validate_scenario(bad)
    assert err.value.reason.split(": ", 1)[1] == "; ".join([
        "no SDC: sdc_track_index is missing",
        f"non-finite map points in element {e} (id {int(good.map.ids[e])})",
        f"tracks_to_predict rows [999] out of range for {good.tracks.num_objects} tracks",
    ])


def test_malformed_arrays(good):
    bad = _tracks(good, heading=good.tracks.heading.astype(np.float64))
    (problem,) = scenario_problems(bad)
    assert problem.startswith("malformed arrays: tracks.heading must have dtype float32")


@pytest.mark.parametrize("sid, reason", [
    ("", "scenario id is empty"),
    ("a" * 257, "scenario id has 257 characters (at most 256)"),
    ("a\nb", "holds the control or unassigned character '\\n'"),
    ("a\u200bb", "holds the control or unassigned character '\\u200b'"),
])
def test_ids_that_cannot_be_names_are_refused(good, sid, reason):
    (problem,) = scenario_problems(dataclasses.replace(good, scenario_id=sid))
    assert reason in problem


def test_an_id_that_is_a_path_is_just_an_id(good):
    assert scenario_problems(dataclasses.replace(good, scenario_id="../../etc/passwd")) == []


def test_implausible_values_in_valid_states(good):
    from occflow_data.scenario.validate import TRACK_VALUE_RANGES

    tr = good.tracks
    a = int(np.flatnonzero(tr.valid[:, 20])[0])
    for name, (lo, hi) in TRACK_VALUE_RANGES.items():
        for value in (hi * 1.01 + 1, lo * 1.01 - 1):
            v = getattr(tr, name).copy()
            v[a, 20] = value
            (problem,) = scenario_problems(_tracks(good, **{name: v}))
            assert problem.startswith(f"implausible (outside [{lo:g}, {hi:g}]) {name} in a valid state: track {a} "
                                      f"(id {int(tr.ids[a])}) step 20 is "), problem
    length = tr.length.copy()
    length[a, 20] = 99.0  # big, but a box
    assert scenario_problems(_tracks(good, length=length)) == []
    length[~tr.valid] = 1e30  # where the state is invalid it does not matter
    assert scenario_problems(_tracks(good, length=length)) == []
    pts = good.map.points.copy()
    pts[3, 0] = 2e6
    e = int(good.map.point_element[3])
    assert scenario_problems(dataclasses.replace(good, map=dataclasses.replace(good.map, points=pts))) == [
        f"implausible map points (a coordinate beyond 1e+06 m) in element {e} (id {int(good.map.ids[e])})"]
