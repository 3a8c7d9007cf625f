"""Read Argoverse 2 motion-forecasting scenarios into canonical Scenarios (pyarrow and json, no av2-api).

A scenario is a directory holding `scenario_<id>.parquet` (one row per track and step: track_id, object_type,
object_category, timestep, position_x/y, heading, velocity_x/y, observed, and the scenario's id, start/end
timestamps, num_timestamps, focal_track_id, city) and its local map `log_map_archive_<...>.json` (lane_segments,
drivable_areas, pedestrian_crossings). The mapping onto the canonical scenario is data (schema/av2.py): object
types to the grids' classes with default box sizes, the "AV" track as the SDC, lane types and lane marks to the
roadgraph types, drivable-area outlines as road edges, pedestrian crossings as crosswalks, centerlines derived from
each lane's two boundaries.

Steps (schema/timeline.py AV2): a train / val scene has 110 steps, current index 49; a test scene stops at step 49
(its parquet says 50 timestamps, or 110 with no row after step 49) and is read as the 50-step history-only layout,
whose samples carry inputs only. Bad input (a missing file, missing columns, wrong column types, non-finite values,
a (track, step) given twice, counts beyond readers/limits.py) raises RecordFormatError naming the file and the
reason; `iter_av2_scenarios` reports it and goes on with the next directory.

Example:
    for s in iter_av2_scenarios(["av2/val/0a1e6f0a-1817-4a98-b02e-db8c9327d151"], on_error=rejects.append):
        ...
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from ..errors import OccflowError, RecordFormatError
from ..scenario.scenario import MapElements, Scenario, SourceRef, Tracks, TrafficLights
from ..scenario.validate import validate_scenario
from ..schema import av2 as spec
from ..schema.timeline import AV2
from ..schema.womd import MapKind, RoadgraphType
from .limits import LIMITS

FORMAT = "av2"

# Columns the reader needs, with the pyarrow type family each must have.
_STRING, _INT, _FLOAT, _BOOL, _NUMBER = "string", "integer", "floating point", "boolean", "number"
REQUIRED_COLUMNS: dict[str, str] = {
    "track_id": _STRING, "object_type": _STRING, "object_category": _INT, "timestep": _INT,
    "position_x": _FLOAT, "position_y": _FLOAT, "heading": _FLOAT, "velocity_x": _FLOAT, "velocity_y": _FLOAT,
    "scenario_id": _STRING, "start_timestamp": _NUMBER, "end_timestamp": _NUMBER, "num_timestamps": _INT,
    "focal_track_id": _STRING,
}
MAP_LAYERS = ("lane_segments", "drivable_areas", "pedestrian_crossings")


def _is(kind: str, t) -> bool:
    import pyarrow as pa

    return {
        _STRING: lambda: pa.types.is_string(t) or pa.types.is_large_string(t),
        _INT: lambda: pa.types.is_integer(t),
        _FLOAT: lambda: pa.types.is_floating(t),
        _BOOL: lambda: pa.types.is_boolean(t),
        _NUMBER: lambda: pa.types.is_integer(t) or pa.types.is_floating(t),
    }[kind]()


def scenario_files(directory: str | os.PathLike) -> tuple[Path, Path]:
    """(parquet, map json) of an AV2 scenario directory.

    Raises:
        RecordFormatError: naming the directory, when it holds no scenario parquet or no map file, or several.
    """
    d = Path(directory)
    found = []
    for pattern, what in (("scenario_*.parquet", "scenario parquet (scenario_<id>.parquet)"),
                          (spec.MAP_FILE_GLOB, "map file (log_map_archive_*.json)")):
        hits = sorted(p for p in d.glob(pattern) if p.is_file())
        if len(hits) != 1:
            raise RecordFormatError(f"{'no' if not hits else f'{len(hits)} files of the'} Argoverse 2 {what} in "
                                    "this scenario directory" + ("" if not hits else ": expected one"), path=str(d))
        found.append(hits[0])
    return found[0], found[1]


def is_scenario_dir(path: str | os.PathLike) -> bool:
    """Whether `path` is a directory holding an AV2 scenario parquet (scenario_*.parquet)."""
    p = Path(path)
    return p.is_dir() and any(q.is_file() for q in p.glob("scenario_*.parquet"))


def _check_size(path: Path) -> None:
    size = path.stat().st_size
    if size > LIMITS.record_bytes:
        raise RecordFormatError(f"file of {size} bytes is over the limit of {LIMITS.record_bytes}", path=str(path))


def _read_table(path: Path):
    """The needed columns of a scenario parquet, checked (names, types, row count) before the data is read."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    _check_size(path)
    try:
        pf = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as e:
        raise RecordFormatError(f"not a parquet file ({e})", path=str(path)) from None
    schema = pf.schema_arrow
    missing = [c for c in REQUIRED_COLUMNS if c not in schema.names]
    if missing:
        raise RecordFormatError(f"an Argoverse 2 scenario parquet needs the columns {missing}, which this one lacks "
                                f"(it has {schema.names})", path=str(path))
    wrong = [f"{c} is {schema.field(c).type}, expected {kind}" for c, kind in REQUIRED_COLUMNS.items()
             if not _is(kind, schema.field(c).type)]
    if "observed" in schema.names and not _is(_BOOL, schema.field("observed").type):
        wrong.append(f"observed is {schema.field('observed').type}, expected boolean")
    if wrong:
        raise RecordFormatError("wrong column types: " + "; ".join(wrong), path=str(path))
    rows = pf.metadata.num_rows
    if rows > LIMITS.states:
        raise RecordFormatError(f"{rows} rows, more than the limit of {LIMITS.states} track states (an Argoverse 2 "
                                "scene has a few thousand)", path=str(path))
    if rows == 0:
        raise RecordFormatError("no rows: the scenario has no tracks", path=str(path))
    try:
        return pf.read(columns=list(REQUIRED_COLUMNS))
    except (pa.ArrowException, OSError) as e:
        raise RecordFormatError(f"cannot read the parquet data ({e})", path=str(path)) from None


def _column(table, name: str, dtype) -> np.ndarray:
    col = table.column(name)
    if col.null_count:
        raise RecordFormatError(f"column {name} holds {col.null_count} nulls")
    return np.asarray(col.to_numpy(zero_copy_only=False)).astype(dtype, copy=False)


def _one_value(values: np.ndarray, name: str):
    first = values[0]
    if not (values == first).all():
        raise RecordFormatError(f"column {name} differs between rows ({first!r} and "
                                f"{values[np.flatnonzero(values != first)[0]]!r}): a parquet holds one scenario")
    return first


def _track_ids(names: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """int64 ids of the distinct track_id strings (the number where it is one, else -1, -2, ... in order) and the
    track index of every row (tracks in order of first appearance)."""
    uniq, first, inverse = np.unique(names, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    ids, negative = np.empty(len(uniq), np.int64), -1
    for j, i in enumerate(order.tolist()):
        name = str(uniq[i])
        if name.isdecimal() and int(name) < 2**63:
            ids[j] = int(name)
        else:
            ids[j], negative = negative, negative - 1
    return ids, rank[inverse.reshape(-1)]


def read_tracks(path: Path) -> dict:
    """The parquet's scenario-level values and its tracks as [A, T] arrays (T = num_timestamps)."""
    table = _read_table(path)
    names = _column(table, "track_id", object)
    step = _column(table, "timestep", np.int64)
    sid = str(_one_value(_column(table, "scenario_id", object), "scenario_id"))
    num_steps = int(_one_value(_column(table, "num_timestamps", np.int64), "num_timestamps"))
    start = float(_one_value(_column(table, "start_timestamp", np.float64), "start_timestamp"))
    end = float(_one_value(_column(table, "end_timestamp", np.float64), "end_timestamp"))
    focal = str(_one_value(_column(table, "focal_track_id", object), "focal_track_id"))
    if not 1 <= num_steps <= LIMITS.steps:
        raise RecordFormatError(f"num_timestamps is {num_steps}, outside 1..{LIMITS.steps} (an Argoverse 2 scene has "
                                f"{AV2.num_steps}, or {AV2.history_only_steps} in the test split)")
    bad = (step < 0) | (step >= num_steps)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise RecordFormatError(f"track {names[i]!r} has a row at timestep {int(step[i])}, outside 0..{num_steps - 1} "
                                f"(num_timestamps {num_steps}); {int(bad.sum())} such rows")
    ids, track = _track_ids(names)
    if len(ids) > LIMITS.tracks:
        raise RecordFormatError(f"{len(ids)} tracks, more than the limit of {LIMITS.tracks}")
    slot = track * num_steps + step
    counts = np.bincount(slot, minlength=len(ids) * num_steps)
    if counts.max() > 1:
        s = int(np.argmax(counts > 1))
        raise RecordFormatError(f"track {names[np.flatnonzero(slot == s)[0]]!r} has {int(counts[s])} rows at timestep "
                                f"{s % num_steps}; {int((counts > 1).sum())} (track, timestep) pairs are given twice")
    values = {}
    for col in ("position_x", "position_y", "heading", "velocity_x", "velocity_y"):
        v = _column(table, col, np.float64)
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise RecordFormatError(f"{col} is {v[i]} at track {names[i]!r}, timestep {int(step[i])}; "
                                    f"{int(bad.sum())} non-finite {col} values")
        values[col] = v
    types = _column(table, "object_type", object)
    category = _column(table, "object_category", np.int64)
    first_row = np.zeros(len(ids), np.int64)
    first_row[track[::-1]] = np.arange(len(track))[::-1]  # the first row of each track (the last write wins)
    track_types = types[first_row]
    unknown = sorted({str(t) for t in track_types} - set(spec.OBJECT_TYPES))
    if unknown:
        raise RecordFormatError(f"unknown object_type {unknown}; Argoverse 2 has {sorted(spec.OBJECT_TYPES)}")
    return {"scenario_id": sid, "num_steps": num_steps, "start_ns": start, "end_ns": end, "focal": focal,
            "names": names[first_row], "ids": ids, "track": track, "step": step, "values": values,
            "types": track_types, "categories": category[first_row]}


def _points(value, what: str) -> np.ndarray:
    """float64 [n, 3] of a JSON list of {"x", "y", "z"} points (z optional, 0)."""
    if not isinstance(value, list) or not value:
        raise RecordFormatError(f"{what} is not a non-empty list of points")
    try:
        pts = np.array([(p["x"], p["y"], p.get("z", 0.0)) for p in value], np.float64)
    except (TypeError, KeyError, ValueError, AttributeError):
        raise RecordFormatError(f"{what} holds a point that is not {{x, y, z}} numbers") from None
    if not np.isfinite(pts).all():
        raise RecordFormatError(f"{what} holds non-finite coordinates")
    return pts


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """`n` points equally spaced along the polyline's length (its ends included), as av2-api's interp_arc."""
    seg = np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        return np.repeat(points[:1], n, axis=0)
    t = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(t, cum, points[:, k]) for k in range(points.shape[1])], axis=1)


def lane_centerline(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The centerline between a lane's boundaries (schema/av2.py): both resampled to the same number of points
    along their length and averaged; a boundary of one point (a cul-de-sac) pairs with every point of the other."""
    if len(left) == 1 or len(right) == 1:
        single, arc = (left, right) if len(left) == 1 else (right, left)
        return (single + arc) / 2.0
    length = max(float(np.linalg.norm(np.diff(b[:, :2], axis=0), axis=1).sum()) for b in (left, right))
    n = max(spec.CENTERLINE_MIN_POINTS, math.ceil(length / spec.CENTERLINE_SPACING_M) + 1)
    return (resample_polyline(left, n) + resample_polyline(right, n)) / 2.0


def _layer(doc: dict, name: str) -> list[tuple[str, dict]]:
    layer = doc.get(name)
    if isinstance(layer, dict):
        items = list(layer.items())
    elif isinstance(layer, list):
        items = [(str(i), f) for i, f in enumerate(layer)]
    else:
        raise RecordFormatError(f"the map has no {name} (an object or list of features)")
    if not all(isinstance(f, dict) for _, f in items):
        raise RecordFormatError(f"{name} holds a feature that is not an object")
    return items


def _feature_id(key: str, feature: dict, name: str) -> int:
    raw = feature.get("id", key)
    try:
        value = int(raw)
    except (TypeError, ValueError):
        raise RecordFormatError(f"{name} feature {key!r} has id {raw!r}, not an integer") from None
    if not -(2**62) < value < 2**62:
        raise RecordFormatError(f"{name} feature id {value} is out of range")
    return value


def read_map(path: Path) -> MapElements:
    """The map of an AV2 scenario as canonical map elements (schema/av2.py says what each layer becomes)."""
    _check_size(path)
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RecordFormatError(f"not a JSON map file ({e})", path=str(path)) from None
    if not isinstance(doc, dict):
        raise RecordFormatError("the map is not a JSON object", path=str(path))
    try:
        return _map_elements(doc)
    except RecordFormatError as e:
        raise RecordFormatError(e.reason, path=str(path)) from None


def _map_elements(doc: dict) -> MapElements:
    layers = {name: _layer(doc, name) for name in MAP_LAYERS}
    if sum(len(v) for v in layers.values()) > LIMITS.map_features:
        raise RecordFormatError(f"more than {LIMITS.map_features} map features")
    ids, kinds, types, shapes, inter = [], [], [], [], []
    seen_lanes: set[int] = set()
    boundaries: dict[bytes, int] = {}

    def add(eid: int, kind: MapKind, rtype: RoadgraphType, pts: np.ndarray, in_intersection: bool = False) -> None:
        ids.append(eid)
        kinds.append(int(kind))
        types.append(int(rtype))
        shapes.append(pts)
        inter.append(in_intersection)

    for key, lane in layers["lane_segments"]:
        lane_id = _feature_id(key, lane, "lane_segments")
        where = f"lane segment {lane_id}"
        if lane_id in seen_lanes:
            raise RecordFormatError(f"{where} is given twice")
        seen_lanes.add(lane_id)
        lane_type = lane.get("lane_type")
        if lane_type not in spec.LANE_TYPES:
            raise RecordFormatError(f"{where} has lane_type {lane_type!r}; Argoverse 2 has {sorted(spec.LANE_TYPES)}")
        left = _points(lane.get("left_lane_boundary"), f"{where} left_lane_boundary")
        right = _points(lane.get("right_lane_boundary"), f"{where} right_lane_boundary")
        in_intersection = lane.get("is_intersection", False)
        if not isinstance(in_intersection, bool):
            raise RecordFormatError(f"{where} has is_intersection {in_intersection!r}, not true or false")
        add(lane_id, MapKind.LANE, spec.LANE_TYPES[lane_type], lane_centerline(left, right), in_intersection)
        for side, pts in (("left", left), ("right", right)):
            mark = lane.get(f"{side}_lane_mark_type", "UNKNOWN")
            if mark not in spec.LANE_MARKS:
                raise RecordFormatError(f"{where} has {side}_lane_mark_type {mark!r}; Argoverse 2 has "
                                        f"{sorted(spec.LANE_MARKS)}")
            rtype = spec.LANE_MARKS[mark]
            if rtype is None or len(pts) < 2:
                continue
            # neighbouring lanes share a boundary: draw it once (either direction)
            key_bytes = min(pts.tobytes(), pts[::-1].tobytes())
            if key_bytes in boundaries:
                continue
            boundaries[key_bytes] = lane_id
            add(-(2 * lane_id + (side == "right")) - 1, MapKind.ROAD_LINE, rtype, pts)
    kind, rtype = spec.MAP_LAYERS["drivable_areas"]
    for key, area in layers["drivable_areas"]:
        area_id = _feature_id(key, area, "drivable_areas")
        pts = _points(area.get("area_boundary"), f"drivable area {area_id} area_boundary")
        if len(pts) > 1 and not np.array_equal(pts[0], pts[-1]):
            pts = np.concatenate([pts, pts[:1]])  # the outline, closed
        add(area_id, kind, rtype, pts)
    kind, rtype = spec.MAP_LAYERS["pedestrian_crossings"]
    for key, crossing in layers["pedestrian_crossings"]:
        cid = _feature_id(key, crossing, "pedestrian_crossings")
        e1 = _points(crossing.get("edge1"), f"pedestrian crossing {cid} edge1")
        e2 = _points(crossing.get("edge2"), f"pedestrian crossing {cid} edge2")
        add(cid, kind, rtype, np.concatenate([e1, e2[::-1]]))  # av2-api's polygon: edge1 then edge2 back
    counts = np.array([len(p) for p in shapes], np.int64)
    if counts.sum() > LIMITS.map_points:
        raise RecordFormatError(f"more than {LIMITS.map_points} map points")
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    points = np.concatenate(shapes) if shapes else np.zeros((0, 3), np.float64)
    return MapElements(ids=np.asarray(ids, np.int64), kinds=np.asarray(kinds, np.int8),
                       types=np.asarray(types, np.int16), offsets=offsets, points=points.astype(np.float64),
                       in_intersection=np.asarray(inter, np.bool_))


def _tracks(t: dict, num_steps: int) -> tuple[Tracks, int]:
    """The canonical tracks of read_tracks' output, cut to `num_steps`, and the SDC's row (-1: none)."""
    a = len(t["ids"])
    keep = t["step"] < num_steps
    track, step = t["track"][keep], t["step"][keep]
    grid = lambda dtype: np.zeros((a, num_steps), dtype)  # noqa: E731
    x, y, heading, vx, vy = grid(np.float64), grid(np.float64), grid(np.float32), grid(np.float32), grid(np.float32)
    valid = grid(np.bool_)
    v = t["values"]
    x[track, step] = v["position_x"][keep]
    y[track, step] = v["position_y"][keep]
    heading[track, step] = v["heading"][keep]
    vx[track, step] = v["velocity_x"][keep]
    vy[track, step] = v["velocity_y"][keep]
    valid[track, step] = True
    types = [spec.OBJECT_TYPES[str(name)] for name in t["types"]]
    length = np.repeat(np.array([ty.length_m for ty in types], np.float32)[:, None], num_steps, axis=1)
    width = np.repeat(np.array([ty.width_m for ty in types], np.float32)[:, None], num_steps, axis=1)
    tracks = Tracks(ids=t["ids"], object_types=np.array([int(ty.object_type) for ty in types], np.int8),
                    x=x, y=y, z=grid(np.float64), length=length, width=width, height=grid(np.float32),
                    heading=heading, velocity_x=vx, velocity_y=vy, valid=valid)
    sdc = np.flatnonzero(t["names"] == spec.AV_TRACK_ID)
    return tracks, int(sdc[0]) if sdc.size else -1


def read_scenario(directory: str | os.PathLike, record: int = 0) -> Scenario:
    """One AV2 scenario directory as a canonical Scenario (`record`: its position in the caller's list, kept in
    its SourceRef).

    Raises:
        RecordFormatError: naming the file at fault and the reason (see the module docstring).
    """
    parquet, map_file = scenario_files(directory)
    try:
        t = read_tracks(parquet)
    except RecordFormatError as e:
        raise RecordFormatError(e.reason, path=str(parquet)) from None
    except (ArithmeticError, IndexError, KeyError, TypeError, ValueError) as e:
        raise RecordFormatError(f"malformed Argoverse 2 scenario: reading it raised {type(e).__name__}: {e}",
                                path=str(parquet)) from e
    except MemoryError:
        raise RecordFormatError("reading this scenario ran out of memory", path=str(parquet)) from None
    try:
        elements = read_map(map_file)
    except RecordFormatError:
        raise
    except (ArithmeticError, IndexError, KeyError, TypeError, ValueError) as e:
        raise RecordFormatError(f"malformed Argoverse 2 map: reading it raised {type(e).__name__}: {e}",
                                path=str(map_file)) from e
    num_steps = t["num_steps"]
    if num_steps == AV2.num_steps and int(t["step"].max()) <= AV2.current_step:
        num_steps = AV2.history_only_steps  # a test scene: it stops at the current step
    tracks, sdc = _tracks(t, num_steps)
    stamps = np.linspace(t["start_ns"], t["end_ns"], t["num_steps"])[:num_steps]
    predict = np.flatnonzero(np.isin(t["categories"], spec.PREDICTED_CATEGORIES)).astype(np.int64)
    focal = t["ids"][t["names"] == t["focal"]]
    return Scenario(
        scenario_id=t["scenario_id"],
        timestamps=((stamps - t["start_ns"]) * 1e-9).astype(np.float64),
        current_time_index=AV2.current_step,
        sdc_index=sdc,
        tracks=tracks,
        tracks_to_predict=predict,
        difficulty=np.zeros(len(predict), np.int8),
        objects_of_interest=focal.astype(np.int64),
        map=elements,
        traffic_lights=TrafficLights.empty(num_steps),
        source=SourceRef(path=str(parquet), record=record, offset=0, format=FORMAT),
        timeline=AV2,
    )


def iter_av2_scenarios(
    directories: Iterable[str | os.PathLike],
    on_error: Callable[[OccflowError], None] | None = None,
    validate: bool = True,
) -> Iterator[Scenario]:
    """Stream the scenarios of AV2 scenario directories, in the order given (record i = the i-th directory).

    Args:
        on_error: None to raise on the first bad scenario; otherwise called with each error while iteration goes
            on with the next directory.
        validate: run `validate_scenario` on each scenario (errors go the same way).
    """
    for i, d in enumerate(directories):
        try:
            scenario = read_scenario(d, record=i)
            if validate:
                validate_scenario(scenario)
        except OccflowError as e:
            if on_error is None:
                raise
            on_error(e)
            continue
        except OSError as e:
            err = RecordFormatError(f"cannot read the scenario directory: {e.strerror or e}", path=str(d))
            if on_error is None:
                raise err from None
            on_error(err)
            continue
        yield scenario


def directory_has_future(directory: str | os.PathLike) -> bool | None:
    """Whether an AV2 scenario directory's scene has a future (False: the test split); None if it does not read."""
    try:
        scenario = read_scenario(directory)
        validate_scenario(scenario)
    except (OccflowError, OSError):
        return None
    return scenario.num_steps == AV2.num_steps
