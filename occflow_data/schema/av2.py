"""How Argoverse 2 motion-forecasting scenes map onto the canonical scenario and the grids' classes, as data.

Defined once here: the reader (readers/av2.py) converts with these tables, the synthetic writer (synth/av2.py)
inverts them, and a dataset's metadata.json records them (`source_dataset`), so what every AV2 type, lane type and
lane mark became is readable beside the samples.

Box sizes: AV2 tracks carry no size, so each object type gets a fixed box (length x width, metres):
- vehicle 4.0 x 2.0 and cyclist / motorcyclist 2.0 x 0.7: av2-api's own estimates, the constants
  `_ESTIMATED_VEHICLE_{LENGTH,WIDTH}_M` and `_ESTIMATED_CYCLIST_{LENGTH,WIDTH}_M` of
  src/av2/datasets/motion_forecasting/viz/scenario_visualization.py (av2-api v0.3.6), which draws AV2 scenes with
  them; the riderless bicycle takes the cyclist box.
- bus 12.0 x 2.55: the longest rigid motor vehicle and the widest vehicle EU Council Directive 96/53/EC (Annex I)
  allows, i.e. a standard single-deck city bus (av2-api has no bus size; it draws buses as points).
- pedestrian 0.95 x 0.80: the median box of the pedestrians of a WOMD v1.1 training scene (10 tracks; av2-api draws
  pedestrians as points).
- static, background, construction, unknown: 0 x 0 (no source gives one; these types are drawn nowhere).
Height is 0 for every type (AV2 has none), and z is 0 (AV2 positions are 2D).
"""

from __future__ import annotations

from dataclasses import dataclass

from .channels import HEIGHT, INPUT_2D_CHANNELS, ROAD_TYPE_CHANNELS, ROAD_TYPES, TRAFFIC_LIGHTS, Z
from .womd import MapKind, ObjectType, RoadgraphType

AV_TRACK_ID = "AV"  # the autonomous vehicle's track: the scene's SDC
SCENARIO_FILE = "scenario_{id}.parquet"  # in a scenario directory named <id>
MAP_FILE_GLOB = "log_map_archive_*.json"  # the scenario's local map (log_map_archive_<id>.json in the release)


@dataclass(frozen=True)
class Av2Type:
    """What an AV2 object_type becomes: a canonical object type (and so a grid class) and a default box."""

    object_type: ObjectType
    length_m: float
    width_m: float
    size_source: str


_AV2_VIZ = "av2-api viz constant"
OBJECT_TYPES: dict[str, Av2Type] = {
    "vehicle": Av2Type(ObjectType.VEHICLE, 4.0, 2.0, f"{_AV2_VIZ} _ESTIMATED_VEHICLE_*_M"),
    "bus": Av2Type(ObjectType.VEHICLE, 12.0, 2.55, "EU Directive 96/53/EC maximum rigid vehicle (12 m x 2.55 m)"),
    "motorcyclist": Av2Type(ObjectType.CYCLIST, 2.0, 0.7, f"{_AV2_VIZ} _ESTIMATED_CYCLIST_*_M"),
    "cyclist": Av2Type(ObjectType.CYCLIST, 2.0, 0.7, f"{_AV2_VIZ} _ESTIMATED_CYCLIST_*_M"),
    "pedestrian": Av2Type(ObjectType.PEDESTRIAN, 0.95, 0.80, "median WOMD pedestrian box (10 tracks of one scene)"),
    "riderless_bicycle": Av2Type(ObjectType.OTHER, 2.0, 0.7, f"{_AV2_VIZ} _ESTIMATED_CYCLIST_*_M"),
    "static": Av2Type(ObjectType.OTHER, 0.0, 0.0, "none (not drawn)"),
    "background": Av2Type(ObjectType.OTHER, 0.0, 0.0, "none (not drawn)"),
    "construction": Av2Type(ObjectType.OTHER, 0.0, 0.0, "none (not drawn)"),
    "unknown": Av2Type(ObjectType.UNSET, 0.0, 0.0, "none (not drawn)"),
}

# Track categories of the parquet's object_category: SCORED_TRACK and FOCAL_TRACK are the tracks to predict.
TRACK_CATEGORIES = {0: "TRACK_FRAGMENT", 1: "UNSCORED_TRACK", 2: "SCORED_TRACK", 3: "FOCAL_TRACK"}
PREDICTED_CATEGORIES = (2, 3)

# lane_type -> the lane's roadgraph type (AV2 has no freeway lanes: its six cities' lanes are surface streets).
LANE_TYPES: dict[str, RoadgraphType] = {
    "VEHICLE": RoadgraphType.LANE_SURFACE_STREET,
    "BUS": RoadgraphType.LANE_SURFACE_STREET,
    "BIKE": RoadgraphType.LANE_BIKE_LANE,
}

# left/right_lane_mark_type -> the road line's type; UNKNOWN = a line in no type channel (only "all road elements");
# NONE (an unpainted, implied boundary) draws no line.
LANE_MARKS: dict[str, RoadgraphType | None] = {
    "DASHED_WHITE": RoadgraphType.ROAD_LINE_BROKEN_SINGLE_WHITE,
    "SOLID_WHITE": RoadgraphType.ROAD_LINE_SOLID_SINGLE_WHITE,
    "DOUBLE_SOLID_WHITE": RoadgraphType.ROAD_LINE_SOLID_DOUBLE_WHITE,
    "DASHED_YELLOW": RoadgraphType.ROAD_LINE_BROKEN_SINGLE_YELLOW,
    "DOUBLE_DASH_YELLOW": RoadgraphType.ROAD_LINE_BROKEN_DOUBLE_YELLOW,
    "SOLID_YELLOW": RoadgraphType.ROAD_LINE_SOLID_SINGLE_YELLOW,
    "DOUBLE_SOLID_YELLOW": RoadgraphType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
    "DASH_SOLID_YELLOW": RoadgraphType.ROAD_LINE_PASSING_DOUBLE_YELLOW,
    "SOLID_DASH_YELLOW": RoadgraphType.ROAD_LINE_PASSING_DOUBLE_YELLOW,
    "DOUBLE_DASH_WHITE": RoadgraphType.UNKNOWN,
    "DASH_SOLID_WHITE": RoadgraphType.UNKNOWN,
    "SOLID_DASH_WHITE": RoadgraphType.UNKNOWN,
    "SOLID_BLUE": RoadgraphType.UNKNOWN,
    "UNKNOWN": RoadgraphType.UNKNOWN,
    "NONE": None,
}

# The map's other layers: drivable-area outlines are the road edges, pedestrian crossings the crosswalks.
MAP_LAYERS: dict[str, tuple[MapKind, RoadgraphType]] = {
    "drivable_areas": (MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY),
    "pedestrian_crossings": (MapKind.CROSSWALK, RoadgraphType.CROSSWALK),
}

# Lane centerlines are derived from the two boundaries as av2-api's compute_midpoint_line does (both resampled to
# the same number of points, equally spaced along their length, then averaged); this many points at least, and
# more on long lanes so that they stay at most CENTERLINE_SPACING_M apart.
CENTERLINE_MIN_POINTS = 10  # av2-api's NUM_CENTERLINE_INTERP_PTS
CENTERLINE_SPACING_M = 1.0


def _filled_road_types() -> set[RoadgraphType]:
    marks = {t for t in LANE_MARKS.values() if t}
    return set(LANE_TYPES.values()) | marks | {t for _, t in MAP_LAYERS.values()}


def unfilled_input_2d_channels() -> list[str]:
    """Names of the input_2d channels AV2 cannot fill: they stay 0 in every AV2 sample."""
    filled = _filled_road_types()
    idx = list(range(Z.start, Z.stop)) + [HEIGHT]
    idx += [ROAD_TYPES.start + k for k, t in enumerate(ROAD_TYPE_CHANNELS) if t not in filled]
    idx += list(range(TRAFFIC_LIGHTS.start, TRAFFIC_LIGHTS.stop))
    return [INPUT_2D_CHANNELS[i] for i in idx]


def source_metadata() -> dict:
    """The `source_dataset` section of an AV2 dataset's metadata.json: every mapping above, as JSON."""
    return {
        "dataset": "Argoverse 2 motion forecasting",
        "licence": "CC BY-NC-SA 4.0 (data); (c) 2022 Argo AI, LLC",
        "sdc": f"the track whose track_id is {AV_TRACK_ID!r}",
        "object_types": {k: {"object_type": v.object_type.name, "length_m": v.length_m, "width_m": v.width_m,
                             "height_m": 0.0, "size_source": v.size_source} for k, v in OBJECT_TYPES.items()},
        "tracks_to_predict": [TRACK_CATEGORIES[c] for c in PREDICTED_CATEGORIES],
        "lane_types": {k: v.name for k, v in LANE_TYPES.items()},
        "lane_marks": {k: (v.name if v is not None else None) for k, v in LANE_MARKS.items()},
        "map_layers": {k: v[1].name for k, v in MAP_LAYERS.items()},
        "lane_centerlines": f"from the lane boundaries, as av2-api compute_midpoint_line (at least "
                            f"{CENTERLINE_MIN_POINTS} points, at most {CENTERLINE_SPACING_M:g} m apart)",
        "unfilled_input_2d_channels": unfilled_input_2d_channels(),
        "not_read": ["z (positions are 2D)", "box sizes (per-type defaults above)", "heights",
                     "traffic-light states", "lane intersections (read, no channel draws them)"],
    }
