"""WOMD type ids as enums (SPEC §1): the numbers of the dataset's protos, below the schema tables that use them."""

from __future__ import annotations

import enum


class ObjectType(enum.IntEnum):
    """Track object types of the Scenario proto (tf.Example uses the same numbers as floats)."""

    UNSET = 0
    VEHICLE = 1
    PEDESTRIAN = 2
    CYCLIST = 3
    OTHER = 4


class MapKind(enum.IntEnum):
    """Which MapFeature oneof a map element came from (tf.Example elements get it from their type)."""

    UNKNOWN = 0
    LANE = 1
    ROAD_LINE = 2
    ROAD_EDGE = 3
    STOP_SIGN = 4
    CROSSWALK = 5
    SPEED_BUMP = 6
    DRIVEWAY = 7


class RoadgraphType(enum.IntEnum):
    """Roadgraph type ids of the tf.Example format; 0 = belongs to no type channel (SPEC §1)."""

    UNKNOWN = 0
    LANE_FREEWAY = 1
    LANE_SURFACE_STREET = 2
    LANE_BIKE_LANE = 3
    ROAD_LINE_BROKEN_SINGLE_WHITE = 6
    ROAD_LINE_SOLID_SINGLE_WHITE = 7
    ROAD_LINE_SOLID_DOUBLE_WHITE = 8
    ROAD_LINE_BROKEN_SINGLE_YELLOW = 9
    ROAD_LINE_BROKEN_DOUBLE_YELLOW = 10
    ROAD_LINE_SOLID_SINGLE_YELLOW = 11
    ROAD_LINE_SOLID_DOUBLE_YELLOW = 12
    ROAD_LINE_PASSING_DOUBLE_YELLOW = 13
    ROAD_EDGE_BOUNDARY = 15
    ROAD_EDGE_MEDIAN = 16
    STOP_SIGN = 17
    CROSSWALK = 18
    SPEED_BUMP = 19
    DRIVEWAY = 20


class TrafficLightState(enum.IntEnum):
    """TrafficSignalLaneState.State."""

    UNKNOWN = 0
    ARROW_STOP = 1
    ARROW_CAUTION = 2
    ARROW_GO = 3
    STOP = 4
    CAUTION = 5
    GO = 6
    FLASHING_STOP = 7
    FLASHING_CAUTION = 8


def kind_of_roadgraph_type(t: int) -> MapKind:
    """The map kind a tf.Example roadgraph type id belongs to."""
    if 1 <= t <= 3:
        return MapKind.LANE
    if 6 <= t <= 13:
        return MapKind.ROAD_LINE
    if t in (15, 16):
        return MapKind.ROAD_EDGE
    return {17: MapKind.STOP_SIGN, 18: MapKind.CROSSWALK, 19: MapKind.SPEED_BUMP, 20: MapKind.DRIVEWAY}.get(
        int(t), MapKind.UNKNOWN
    )


POLYGON_KINDS = frozenset({MapKind.CROSSWALK, MapKind.SPEED_BUMP, MapKind.DRIVEWAY})
