"""A small synthetic road network in a local frame: a 4-lane main road crossed by a 2-lane road, with a bike lane,
turn lanes, lane markings, road edges, a crosswalk, a speed bump, a stop sign and a driveway.

Centre lines are sampled every 0.5 m, like WOMD's. Local frame: main road along +x (eastbound lanes at y < 0,
right-hand traffic), crossing road along y at x = CROSS_X. The generator rotates and shifts it into a world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..schema.womd import MapKind, RoadgraphType

SPACING = 0.5
LANE_WIDTH = 3.7
HALF_LENGTH = 130.0
CROSS_X = 30.0
CROSS_HALF = 2 * LANE_WIDTH + 2.0  # half-width of the main road's carriageway incl. bike lane and shoulder


@dataclass(frozen=True)
class Lane:
    """A drivable centre line: points [n, 2] (local x, y), unit tangents [n, 2], arc length [n]."""

    feature_id: int
    points: np.ndarray
    tangents: np.ndarray
    arc: np.ndarray
    lane_type: int  # RoadgraphType id 1..3, or 0 for an undefined lane
    role: str  # "car", "bike", "turn"

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions [k, 2] and unit tangents [k, 2] at arc lengths s [k] (clamped to the lane)."""
        s = np.clip(s, 0.0, self.length)
        pos = np.stack([np.interp(s, self.arc, self.points[:, i]) for i in (0, 1)], axis=-1)
        tan = np.stack([np.interp(s, self.arc, self.tangents[:, i]) for i in (0, 1)], axis=-1)
        return pos, tan / np.linalg.norm(tan, axis=-1, keepdims=True)


@dataclass(frozen=True)
class MapFeatureSpec:
    """One map feature in the local frame: kind, SPEC roadgraph type, points [n, 2]."""

    feature_id: int
    kind: MapKind
    rg_type: int
    points: np.ndarray
    controlled_lanes: tuple[int, ...] = ()


@dataclass(frozen=True)
class RoadNetwork:
    """Lanes agents drive on, all map features (lanes included) and the lanes traffic lights control."""

    lanes: dict[str, Lane]
    features: list[MapFeatureSpec]
    signal_stops: dict[str, float]  # lane name -> arc length of its stop line
    signal_groups: dict[str, list[str]]  # signal group -> lanes showing the same state


def turtle_path(x: float, y: float, heading: float, pieces: list[tuple[float, float]]) -> np.ndarray:
    """Points [n, 2] every ~SPACING m along pieces of (length m, curvature 1/m) from pose (x, y, heading)."""
    lengths = np.array([p[0] for p in pieces], dtype=np.float64)
    curv = np.array([p[1] for p in pieces], dtype=np.float64)
    ends = np.cumsum(lengths)
    starts = ends - lengths
    start_heading = heading + np.r_[0.0, np.cumsum(curv * lengths)[:-1]]
    s = np.linspace(0.0, ends[-1], int(round(ends[-1] / SPACING)) + 1)
    piece = np.minimum(np.searchsorted(ends, s, side="left"), len(pieces) - 1)
    h = start_heading[piece] + curv[piece] * (s - starts[piece])
    # Chord directions between samples: the mean heading is exact inside an arc.
    mid = 0.5 * (h[1:] + h[:-1])
    ds = np.diff(s)
    xs = x + np.r_[0.0, np.cumsum(np.cos(mid) * ds)]
    ys = y + np.r_[0.0, np.cumsum(np.sin(mid) * ds)]
    return np.stack([xs, ys], axis=-1)


def _lane(fid: int, points: np.ndarray, lane_type: int, role: str) -> Lane:
    d = np.gradient(points, axis=0)
    tangents = d / np.linalg.norm(d, axis=-1, keepdims=True)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))]
    return Lane(fid, points, tangents, arc, lane_type, role)


def _line(x0: float, x1: float, y: float) -> np.ndarray:
    xs = np.linspace(x0, x1, int(round(abs(x1 - x0) / SPACING)) + 1)
    return np.stack([xs, np.full_like(xs, y)], axis=-1)


def _vline(x: float, y0: float, y1: float) -> np.ndarray:
    return _line(y0, y1, x)[:, ::-1].copy()


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def build_road_network(rng: np.random.Generator, first_id: int = 100) -> RoadNetwork:
    """A road network with slightly random lane types, turn radius and marking types."""
    ids = iter(range(first_id, first_id + 1000))
    w = LANE_WIDTH
    car_type = int(rng.choice([RoadgraphType.LANE_SURFACE_STREET, RoadgraphType.LANE_FREEWAY], p=[0.8, 0.2]))
    radius = float(rng.uniform(7.0, 11.0))
    lanes: dict[str, Lane] = {}
    L = HALF_LENGTH
    lanes["east_inner"] = _lane(next(ids), _line(-L, L, -0.5 * w), car_type, "car")
    lanes["east_outer"] = _lane(next(ids), _line(-L, L, -1.5 * w), car_type, "car")
    lanes["west_inner"] = _lane(next(ids), _line(L, -L, 0.5 * w), car_type, "car")
    lanes["west_outer"] = _lane(next(ids), _line(L, -L, 1.5 * w), car_type, "car")
    lanes["north"] = _lane(next(ids), _vline(CROSS_X + 0.5 * w, -L, L), RoadgraphType.LANE_SURFACE_STREET, "car")
    lanes["south"] = _lane(next(ids), _vline(CROSS_X - 0.5 * w, L, -L), RoadgraphType.LANE_SURFACE_STREET, "car")
    lanes["bike_east"] = _lane(next(ids), _line(-L, L, -2 * w - 0.9), RoadgraphType.LANE_BIKE_LANE, "bike")
    # Right turn east_outer -> south, left turn west_inner -> south (quarter arcs with straight lead-in/out).
    x_turn = CROSS_X - 0.5 * w - radius
    lanes["turn_right"] = _lane(
        next(ids),
        turtle_path(x_turn - 40.0, -1.5 * w, 0.0, [(40.0, 0.0), (np.pi / 2 * radius, -1.0 / radius), (40.0, 0.0)]),
        car_type, "turn",
    )
    lanes["turn_left"] = _lane(
        next(ids),
        turtle_path(CROSS_X + 40.0 + 0.5 * w, 0.5 * w, np.pi,
                    [(40.0, 0.0), (np.pi / 2 * (w * 1.0), 1.0 / w), (40.0, 0.0)]),
        0 if rng.random() < 0.5 else car_type, "turn",  # sometimes an UNDEFINED lane type
    )
    features = [MapFeatureSpec(l.feature_id, MapKind.LANE, l.lane_type, l.points) for l in lanes.values()]

    def add(kind: MapKind, rg_type: int, pts: np.ndarray, controlled: tuple[int, ...] = ()) -> None:
        features.append(MapFeatureSpec(next(ids), kind, rg_type, pts, controlled))

    gap0, gap1 = CROSS_X - CROSS_HALF + 2.0, CROSS_X + CROSS_HALF - 2.0  # markings stop at the junction box
    centre = int(
        rng.choice([RoadgraphType.ROAD_LINE_SOLID_DOUBLE_YELLOW, RoadgraphType.ROAD_LINE_PASSING_DOUBLE_YELLOW])
    )
    for x0, x1 in ((-L, gap0), (gap1, L)):
        add(MapKind.ROAD_LINE, centre, _line(x0, x1, 0.0))
        add(MapKind.ROAD_LINE, RoadgraphType.ROAD_LINE_BROKEN_SINGLE_WHITE, _line(x0, x1, -w))
        add(MapKind.ROAD_LINE, RoadgraphType.ROAD_LINE_BROKEN_SINGLE_WHITE, _line(x0, x1, w))
        add(MapKind.ROAD_LINE, RoadgraphType.ROAD_LINE_SOLID_SINGLE_WHITE, _line(x0, x1, -2 * w))
        add(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY, _line(x0, x1, -CROSS_HALF))
        add(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY, _line(x0, x1, CROSS_HALF - 2.0))
    cross_lines = (RoadgraphType.ROAD_LINE_SOLID_SINGLE_YELLOW, RoadgraphType.ROAD_LINE_BROKEN_DOUBLE_YELLOW,
                   RoadgraphType.ROAD_LINE_BROKEN_SINGLE_YELLOW, RoadgraphType.ROAD_LINE_SOLID_DOUBLE_WHITE)
    for y0, y1 in ((-L, -CROSS_HALF), (CROSS_HALF, L)):
        add(MapKind.ROAD_LINE, int(rng.choice(cross_lines)), _vline(CROSS_X, y0, y1))
        add(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY, _vline(CROSS_X - w - 1.0, y0, y1))
        add(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_BOUNDARY, _vline(CROSS_X + w + 1.0, y0, y1))
    # A median island west of the junction, and a faded marking of unknown type (no type channel).
    add(MapKind.ROAD_EDGE, RoadgraphType.ROAD_EDGE_MEDIAN, np.r_[_line(-60.0, -20.0, 0.6), _line(-20.0, -60.0, -0.6)])
    add(MapKind.ROAD_LINE, RoadgraphType.UNKNOWN, _line(-100.0, -80.0, 2 * w))
    add(MapKind.CROSSWALK, RoadgraphType.CROSSWALK, _rect(gap0 - 6.0, gap0 - 2.0, -CROSS_HALF, CROSS_HALF - 2.0))
    add(MapKind.SPEED_BUMP, RoadgraphType.SPEED_BUMP, _rect(-70.0, -69.0, -2 * w, 0.0))
    add(MapKind.DRIVEWAY, RoadgraphType.DRIVEWAY,
        np.array([[-32.0, -CROSS_HALF], [-26.0, -CROSS_HALF], [-27.0, -CROSS_HALF - 8.0], [-31.0, -CROSS_HALF - 8.0],
                  [-32.5, -CROSS_HALF - 4.0]]))
    north = lanes["north"]
    add(MapKind.STOP_SIGN, RoadgraphType.STOP_SIGN, np.array([[CROSS_X + w + 0.5, -CROSS_HALF - 1.5]]),
        controlled=(north.feature_id,))
    signal_groups = {
        "main": ["east_inner", "east_outer", "west_inner", "west_outer", "bike_east"],
        "cross": ["south"],
        "arrow": ["turn_left"],
        "right": ["turn_right"],
    }
    stops = {
        "east_inner": gap0 - 7.0 + L, "east_outer": gap0 - 7.0 + L, "bike_east": gap0 - 7.0 + L,
        "west_inner": L - (gap1 + 1.0), "west_outer": L - (gap1 + 1.0), "south": L - (CROSS_HALF + 1.0),
        "turn_left": 39.0, "turn_right": 30.0,
    }
    return RoadNetwork(lanes=lanes, features=features, signal_stops=stops, signal_groups=signal_groups)
