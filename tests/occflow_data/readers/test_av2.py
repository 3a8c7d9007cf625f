"""The Argoverse 2 reader on the real shared scenario and on synthetic ones: what it reads, and every bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from occflow_data.errors import RecordFormatError, ScenarioValidationError
from occflow_data.readers.av2 import iter_av2_scenarios, lane_centerline, read_scenario, scenario_files
from occflow_data.readers.limits import RecordLimits
from occflow_data.scenario.validate import scenario_problems, validate_scenario
from occflow_data.schema.timeline import AV2
from occflow_data.schema.womd import MapKind, ObjectType, RoadgraphType
from occflow_data.synth.av2 import generate_av2_scene, parquet_table, write_av2_scene


def test_the_real_scenario(av2_scenario_dir: Path):
    s = read_scenario(av2_scenario_dir)
    table = pq.read_table(scenario_files(av2_scenario_dir)[0])
    assert table.num_rows == 2434
    assert s.scenario_id == "0a1e6f0a-1817-4a98-b02e-db8c9327d151" and s.timeline == AV2
    assert (s.num_steps, s.current_time_index) == (110, 49) and scenario_problems(s) == []
    tr = s.tracks
    names = table.column("track_id").to_pylist()
    assert tr.num_objects == len(set(names)) and int(tr.valid.sum()) == 2434
    assert tr.valid[s.sdc_index].all() and tr.ids[s.sdc_index] < 0  # "AV": not a number, a negative id
    assert s.objects_of_interest.tolist() == [int(table.column("focal_track_id")[0].as_py())]
    # every row lands at its track and step with its values
    i = 1000
    row = {k: table.column(k)[i].as_py() for k in ("track_id", "timestep", "position_x", "heading", "object_type")}
    a = list(dict.fromkeys(names)).index(row["track_id"])
    assert tr.x[a, row["timestep"]] == row["position_x"] and tr.valid[a, row["timestep"]]
    assert tr.heading[a, row["timestep"]] == np.float32(row["heading"])
    # the types of the table in schema/av2.py; vehicles get av2-api's 4 x 2 m box
    kinds = {n: t for n, t in zip(names, table.column("object_type").to_pylist())}
    vehicles = [list(dict.fromkeys(names)).index(n) for n, t in kinds.items() if t == "vehicle"]
    assert (tr.object_types[vehicles] == ObjectType.VEHICLE).all()
    assert (tr.length[vehicles] == 4.0).all() and (tr.width[vehicles] == 2.0).all() and (tr.height == 0).all()
    static = [list(dict.fromkeys(names)).index(n) for n, t in kinds.items() if t in ("static", "background")]
    assert (tr.object_types[static] == ObjectType.OTHER).all()
    assert (s.timestamps[1] - s.timestamps[0]) == pytest.approx(0.1) and s.timestamps[0] == 0.0
    # the map: 71 lane segments, 2 drivable areas as road edges, 6 crossings
    m = s.map
    assert (m.kinds == MapKind.LANE).sum() == 71 and (m.kinds == MapKind.CROSSWALK).sum() == 6
    assert ((m.kinds == MapKind.ROAD_EDGE) & (m.types == RoadgraphType.ROAD_EDGE_BOUNDARY)).sum() == 2
    assert (m.kinds == MapKind.ROAD_LINE).sum() > 0 and m.in_intersection[m.kinds == MapKind.LANE].any()


def test_derived_centerlines_follow_the_release_ones(av2_scenario_dir: Path):
    """The centerlines derived from the boundaries lie on the release's own centerline polylines (within 0.3 m)."""
    doc = json.loads(scenario_files(av2_scenario_dir)[1].read_text())
    worst = 0.0
    for lane in doc["lane_segments"].values():
        pts = lambda k: np.array([[p["x"], p["y"], p.get("z", 0.0)] for p in lane[k]])  # noqa: E731
        derived, given = lane_centerline(pts("left_lane_boundary"), pts("right_lane_boundary")), pts("centerline")
        seg_a, seg_b = given[:-1, :2], given[1:, :2]
        d = seg_b - seg_a
        t = np.clip(((derived[:, None, :2] - seg_a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0, 1)
        near = seg_a + t[..., None] * d
        worst = max(worst, float(np.linalg.norm(derived[:, None, :2] - near, axis=-1).min(axis=1).max()))
    assert worst < 0.3


def test_synthetic_scenes_read_with_every_type(av2_synth):
    scenes = list(iter_av2_scenarios(av2_synth["train"]))
    assert [s.source.record for s in scenes] == [0, 1, 2]
    for s in scenes:
        validate_scenario(s)
        assert s.tracks.valid[s.sdc_index].all() and s.num_steps == 110
        table = pq.read_table(s.source.path)
        kinds = dict(zip(table.column("track_id").to_pylist(), table.column("object_type").to_pylist()))
        ids = list(dict.fromkeys(table.column("track_id").to_pylist()))
        want = {"vehicle": ObjectType.VEHICLE, "bus": ObjectType.VEHICLE, "motorcyclist": ObjectType.CYCLIST,
                "cyclist": ObjectType.CYCLIST, "pedestrian": ObjectType.PEDESTRIAN, "unknown": ObjectType.UNSET,
                "static": ObjectType.OTHER, "construction": ObjectType.OTHER, "riderless_bicycle": ObjectType.OTHER,
                "background": ObjectType.OTHER}
        for tid, kind in kinds.items():
            assert s.tracks.object_types[ids.index(tid)] == want[kind]
    assert {k for s in scenes for k in pq.read_table(s.source.path).column("object_type").to_pylist()} >= {
        "vehicle", "bus", "motorcyclist", "cyclist", "pedestrian"}


def test_test_split_layouts(av2_synth, tmp_path: Path):
    """AV2 test scenes stop at step 49: num_timestamps 50, or 110 with no row after step 49; any other count is
    refused with the layout expected."""
    full = read_scenario(av2_synth["train"][0])
    cut = read_scenario(av2_synth["test"][0])
    assert (cut.num_steps, cut.current_time_index) == (50, 49) and scenario_problems(cut) == []
    seen = full.tracks.valid[:, :50].any(axis=1)  # the test split lists the tracks observed by step 49, in order
    assert np.array_equal(cut.tracks.ids, full.tracks.ids[seen])
    for name in ("x", "y", "heading", "valid", "length"):
        assert np.array_equal(getattr(cut.tracks, name), getattr(full.tracks, name)[seen, :50])
    scene = generate_av2_scene(0, 0)
    table = parquet_table(scene).filter(pc.less_equal(parquet_table(scene)["timestep"], 49))
    d = write_av2_scene(tmp_path / "t110", scene, table)  # num_timestamps still 110, rows up to 49
    assert read_scenario(d).num_steps == 50
    rows = parquet_table(scene).num_rows
    table = _set(parquet_table(scene), "num_timestamps", pa.array([120] * rows, pa.int64()))
    d = write_av2_scene(tmp_path / "t120", scene, table)
    with pytest.raises(ScenarioValidationError, match=r"scenario_.*\.parquet: scenario '.*': expected 110 steps "
                                                      r"\(train, val\) or 50 steps \(test split\) with current index "
                                                      r"49, got 120 steps with current index 49"):
        validate_scenario(read_scenario(d))


def _set(table: pa.Table, name: str, column: pa.Array) -> pa.Table:
    return table.set_column(table.schema.get_field_index(name), name, column)


def _damaged(tmp_path: Path, name: str, edit) -> Path:
    scene = generate_av2_scene(0, 1)
    return write_av2_scene(tmp_path / name, scene, edit(parquet_table(scene)))


@pytest.mark.parametrize("name, edit, message", [
    ("missing_column", lambda t: t.drop_columns(["heading"]),
     r"needs the columns \['heading'\], which this one lacks"),
    ("wrong_type", lambda t: _set(t, "timestep", t["timestep"].cast(pa.float64())),
     r"wrong column types: timestep is double, expected integer"),
    ("nan_position", lambda t: _set(t, "position_x", pa.array(
        np.where(np.arange(t.num_rows) == 7, np.nan, t["position_x"].to_numpy()))),
     r"position_x is nan at track '.*', timestep \d+; 1 non-finite position_x values"),
    ("duplicate_rows", lambda t: pa.concat_tables([t, t.slice(5, 2)]),
     r"track '.*' has 2 rows at timestep \d+; 2 \(track, timestep\) pairs are given twice"),
    ("step_outside", lambda t: _set(t, "timestep", pa.array(np.where(np.arange(t.num_rows) == 3, 500,
                                                                    t["timestep"].to_numpy()))),
     r"has a row at timestep 500, outside 0..109"),
    ("two_scenarios", lambda t: _set(t, "scenario_id", pa.array(["a"] + ["b"] * (t.num_rows - 1))),
     r"column scenario_id differs between rows \('a' and 'b'\): a parquet holds one scenario"),
    ("unknown_type", lambda t: _set(t, "object_type", pa.array(["hovercraft"] * t.num_rows)),
     r"unknown object_type \['hovercraft'\]"),
    ("null_track", lambda t: _set(t, "track_id", pa.array([None] + t["track_id"].to_pylist()[1:], pa.string())),
     r"column track_id holds 1 nulls"),
    ("absurd_steps", lambda t: _set(t, "num_timestamps", pa.array([10**9] * t.num_rows, pa.int64())),
     r"num_timestamps is 1000000000, outside 1..1000 \(an Argoverse 2 scene has 110, or 50 in the test split\)"),
])
def test_bad_parquets_are_one_line_errors_naming_the_file(tmp_path: Path, name, edit, message):
    d = _damaged(tmp_path, name, edit)
    with pytest.raises(RecordFormatError, match=message) as e:
        read_scenario(d)
    assert str(e.value).startswith(f"{scenario_files(d)[0]}: ") and "\n" not in str(e.value)


def test_missing_files_and_bad_maps(av2_synth, tmp_path: Path):
    d = tmp_path / "nomap"
    shutil.copytree(av2_synth["train"][0], d)
    map_file = scenario_files(d)[1]
    doc = json.loads(map_file.read_text())
    map_file.unlink()
    with pytest.raises(RecordFormatError, match=r"nomap: no Argoverse 2 map file \(log_map_archive_\*\.json\) in "
                                                r"this scenario directory"):
        read_scenario(d)
    for bad, message in (("{not json", "not a JSON map file"), (json.dumps({"lane_segments": {}}),
                                                                "the map has no drivable_areas"),
                         (json.dumps({**doc, "lane_segments": {"1": {**next(iter(doc["lane_segments"].values())),
                                                                     "lane_type": "TRAM"}}}),
                          r"lane segment \d+ has lane_type 'TRAM'")):
        map_file.write_text(bad)
        with pytest.raises(RecordFormatError, match=message) as e:
            read_scenario(d)
        assert str(e.value).startswith(str(map_file))


def test_absurd_row_counts_are_refused_before_reading(tmp_path: Path, monkeypatch):
    import occflow_data.readers.av2 as av2

    d = _damaged(tmp_path, "rows", lambda t: t)
    monkeypatch.setattr(av2, "LIMITS", RecordLimits(states=100))
    with pytest.raises(RecordFormatError, match=r"\d+ rows, more than the limit of 100 track states"):
        read_scenario(d)


def test_a_bad_scene_is_rejected_and_the_rest_kept(av2_synth, tmp_path: Path):
    bad = _damaged(tmp_path, "bad", lambda t: t.drop_columns(["velocity_x"]))
    errors = []
    scenes = list(iter_av2_scenarios([av2_synth["train"][0], bad, av2_synth["train"][1]], on_error=errors.append))
    assert [s.source.record for s in scenes] == [0, 2] and len(errors) == 1
    assert errors[0].path.endswith(".parquet") and "velocity_x" in errors[0].reason
