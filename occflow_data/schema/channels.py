"""Channel tables of the 98-channel 2D input and the 6 features of the sparse 3D input (SPEC §5)."""

from __future__ import annotations

from ..scenario.types import RoadgraphType, TrafficLightState

HISTORY = range(11)

# The 17 roadgraph types that get a channel each, in SPEC order (lane freeway ... driveway).
ROAD_TYPE_CHANNELS: tuple[RoadgraphType, ...] = (
    RoadgraphType.LANE_FREEWAY,
    RoadgraphType.LANE_SURFACE_STREET,
    RoadgraphType.LANE_BIKE_LANE,
    RoadgraphType.ROAD_LINE_BROKEN_SINGLE_WHITE,
    RoadgraphType.ROAD_LINE_SOLID_SINGLE_WHITE,
    RoadgraphType.ROAD_LINE_SOLID_DOUBLE_WHITE,
    RoadgraphType.ROAD_LINE_BROKEN_SINGLE_YELLOW,
    RoadgraphType.ROAD_LINE_BROKEN_DOUBLE_YELLOW,
    RoadgraphType.ROAD_LINE_SOLID_SINGLE_YELLOW,
    RoadgraphType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
    RoadgraphType.ROAD_LINE_PASSING_DOUBLE_YELLOW,
    RoadgraphType.ROAD_EDGE_BOUNDARY,
    RoadgraphType.ROAD_EDGE_MEDIAN,
    RoadgraphType.STOP_SIGN,
    RoadgraphType.CROSSWALK,
    RoadgraphType.SPEED_BUMP,
    RoadgraphType.DRIVEWAY,
)

# The 9 traffic-light states, in SPEC order (unknown ... flashing caution).
TRAFFIC_LIGHT_CHANNELS: tuple[TrafficLightState, ...] = tuple(TrafficLightState)


def _build_2d() -> tuple[str, ...]:
    names: list[str] = []
    names += [f"vehicle_occupancy_t{t}" for t in HISTORY]
    names += [f"ped_cyclist_occupancy_t{t}" for t in HISTORY]
    for attr in ("z", "velocity_x", "velocity_y", "speed"):
        names += [f"{attr}_t{t}" for t in HISTORY]
    names += ["width", "height", "length"]
    names += ["road_all"]
    names += [f"road_{t.name.lower()}" for t in ROAD_TYPE_CHANNELS]
    names += [f"traffic_light_{s.name.lower()}" for s in TRAFFIC_LIGHT_CHANNELS]
    names += ["lane_direction_cos", "lane_direction_sin"]
    return tuple(names)


INPUT_2D_CHANNELS: tuple[str, ...] = _build_2d()
assert len(INPUT_2D_CHANNELS) == 98, len(INPUT_2D_CHANNELS)
# Unit of each channel: "1" for 0/1 masks and the dimensionless lane direction.
INPUT_2D_UNITS: tuple[str, ...] = tuple(
    "m" if n.startswith(("z_", "width", "height", "length")) else "m/s" if n.startswith(("velocity", "speed")) else "1"
    for n in INPUT_2D_CHANNELS
)

# Channel slices of input_2d, named once so no module hard-codes offsets.
VEHICLE_OCCUPANCY = slice(0, 11)
PED_CYCLIST_OCCUPANCY = slice(11, 22)
Z = slice(22, 33)
VELOCITY_X = slice(33, 44)
VELOCITY_Y = slice(44, 55)
SPEED = slice(55, 66)
WIDTH, HEIGHT, LENGTH = 66, 67, 68
ROAD_ALL = 69
ROAD_TYPES = slice(70, 87)
TRAFFIC_LIGHTS = slice(87, 96)
LANE_DIR_COS, LANE_DIR_SIN = 96, 97
ROAD = slice(69, 98)
# Groups, for rendering and inspection.
CHANNEL_GROUPS: dict[str, slice] = {
    "vehicle_occupancy": VEHICLE_OCCUPANCY,
    "ped_cyclist_occupancy": PED_CYCLIST_OCCUPANCY,
    "z": Z,
    "velocity_x": VELOCITY_X,
    "velocity_y": VELOCITY_Y,
    "speed": SPEED,
    "box_size": slice(66, 69),
    "road_all": slice(69, 70),
    "road_types": ROAD_TYPES,
    "traffic_lights": TRAFFIC_LIGHTS,
    "lane_direction": slice(96, 98),
}

INPUT_3D_FEATURES: tuple[str, ...] = (
    "vehicle_occupancy",
    "pedestrian_occupancy",
    "cyclist_occupancy",
    "road_center",
    "road_edge",
    "road_other",
)
INPUT_3D_TIME_STEPS = 11
