"""The canonical in-memory scenario: small frozen dataclasses of numpy arrays, one for each part of a scene.

Both WOMD record formats convert to this (readers/), and the rasterizer reads only this. Values that can be
absent carry a boolean `valid` mask rather than sentinels.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..schema.timeline import WOMD, Timeline
from ..schema.womd import MapKind, ObjectType


def _check(name: str, arr: np.ndarray, dtype, shape: tuple) -> None:
    if not isinstance(arr, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(arr).__name__}")
    if arr.dtype != np.dtype(dtype):
        raise TypeError(f"{name} must have dtype {np.dtype(dtype)}, got {arr.dtype}")
    if len(arr.shape) != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ValueError(f"{name} must have shape {shape} (None = any), got {arr.shape}")


@dataclass(frozen=True)
class Tracks:
    """Agent trajectories, A agents x T steps (world frame).

    Fields:
        ids: int64 [A] track ids.
        object_types: int8 [A] ObjectType values.
        x, y, z: float64 [A, T] box centre (m).
        length, width, height: float32 [A, T] box size (m).
        heading: float32 [A, T] yaw (rad, world frame).
        velocity_x, velocity_y: float32 [A, T] (m/s, world frame).
        valid: bool [A, T].
    """

    ids: np.ndarray
    object_types: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    heading: np.ndarray
    velocity_x: np.ndarray
    velocity_y: np.ndarray
    valid: np.ndarray

    @property
    def num_objects(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_steps(self) -> int:
        return int(self.valid.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.num_objects, self.num_steps)

    def validate(self) -> None:
        """Check dtypes and shapes of every field."""
        a, t = self.valid.shape if self.valid.ndim == 2 else (None, None)
        _check("tracks.valid", self.valid, np.bool_, (None, None))
        _check("tracks.ids", self.ids, np.int64, (a,))
        _check("tracks.object_types", self.object_types, np.int8, (a,))
        for name in ("x", "y", "z"):
            _check(f"tracks.{name}", getattr(self, name), np.float64, (a, t))
        for name in ("length", "width", "height", "heading", "velocity_x", "velocity_y"):
            _check(f"tracks.{name}", getattr(self, name), np.float32, (a, t))

    def of_type(self, *types: ObjectType) -> np.ndarray:
        """Boolean [A] mask of tracks whose type is one of `types`."""
        return np.isin(self.object_types, np.asarray([int(t) for t in types], dtype=np.int8))

    def select(self, index: np.ndarray) -> Tracks:
        """A new Tracks holding only the agents picked by `index` (mask or indices)."""
        return Tracks(**{f.name: getattr(self, f.name)[index] for f in fields(self)})


@dataclass(frozen=True)
class MapElements:
    """Static map elements as flattened points: element e owns points [offsets[e], offsets[e+1]).

    Fields:
        ids: int64 [E] map feature ids (for lanes: the id traffic lights refer to).
        kinds: int8 [E] MapKind values.
        types: int16 [E] RoadgraphType values (0 = no type channel).
        offsets: int64 [E + 1] start of each element's points, offsets[0] == 0, offsets[-1] == P.
        points: float64 [P, 3] x, y, z (world frame).
        in_intersection: bool [E] whether a lane lies in an intersection, where the source says it (Argoverse 2
            lane segments); all False where it does not (WOMD; the default). No input channel draws it.
    Polylines are lanes, road lines and road edges; crosswalks, speed bumps and driveways are polygons;
    a stop sign is a single point.
    """

    ids: np.ndarray
    kinds: np.ndarray
    types: np.ndarray
    offsets: np.ndarray
    points: np.ndarray
    in_intersection: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.in_intersection is None:
            object.__setattr__(self, "in_intersection", np.zeros(np.shape(self.ids)[:1], np.bool_))

    @property
    def num_elements(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def point_element(self) -> np.ndarray:
        """int64 [P]: the element index of every point."""
        return np.repeat(np.arange(self.num_elements, dtype=np.int64), np.diff(self.offsets))

    def validate(self) -> None:
        """Check dtypes, shapes and offsets."""
        e = self.ids.shape[0]
        _check("map.ids", self.ids, np.int64, (None,))
        _check("map.kinds", self.kinds, np.int8, (e,))
        _check("map.types", self.types, np.int16, (e,))
        _check("map.offsets", self.offsets, np.int64, (e + 1,))
        _check("map.points", self.points, np.float64, (None, 3))
        _check("map.in_intersection", self.in_intersection, np.bool_, (e,))
        if self.offsets[0] != 0 or self.offsets[-1] != self.points.shape[0] or np.any(np.diff(self.offsets) < 0):
            raise ValueError("map.offsets must start at 0, end at the number of points and not decrease")

    def element(self, e: int) -> np.ndarray:
        """float64 [n, 3] points of element e."""
        return self.points[self.offsets[e] : self.offsets[e + 1]]

    @staticmethod
    def empty() -> MapElements:
        return MapElements(
            ids=np.zeros(0, np.int64),
            kinds=np.zeros(0, np.int8),
            types=np.zeros(0, np.int16),
            offsets=np.zeros(1, np.int64),
            points=np.zeros((0, 3), np.float64),
        )

    def is_kind(self, *kinds: MapKind) -> np.ndarray:
        """Boolean [E] mask of elements of the given kinds."""
        return np.isin(self.kinds, np.asarray([int(k) for k in kinds], dtype=np.int8))


@dataclass(frozen=True)
class TrafficLights:
    """Traffic-light states per step, T steps x L slots (slots need not be the same light across steps).

    Fields:
        lane_ids: int64 [T, L] id of the controlled lane (a MapElements id).
        states: int8 [T, L] TrafficLightState values.
        stop_points: float64 [T, L, 3] stop point x, y, z (world frame).
        valid: bool [T, L].
    """

    lane_ids: np.ndarray
    states: np.ndarray
    stop_points: np.ndarray
    valid: np.ndarray

    @property
    def num_slots(self) -> int:
        return int(self.valid.shape[1])

    def validate(self, num_steps: int) -> None:
        """Check dtypes and shapes."""
        l = self.valid.shape[1] if self.valid.ndim == 2 else None
        _check("traffic_lights.valid", self.valid, np.bool_, (num_steps, None))
        _check("traffic_lights.lane_ids", self.lane_ids, np.int64, (num_steps, l))
        _check("traffic_lights.states", self.states, np.int8, (num_steps, l))
        _check("traffic_lights.stop_points", self.stop_points, np.float64, (num_steps, l, 3))

    @staticmethod
    def empty(num_steps: int) -> TrafficLights:
        return TrafficLights(
            lane_ids=np.zeros((num_steps, 0), np.int64),
            states=np.zeros((num_steps, 0), np.int8),
            stop_points=np.zeros((num_steps, 0, 3), np.float64),
            valid=np.zeros((num_steps, 0), np.bool_),
        )


@dataclass(frozen=True)
class SourceRef:
    """Where a scenario came from: file, record index in the file and byte offset of its frame."""

    path: str
    record: int
    offset: int
    format: str  # "scenario", "tf_example" or "av2"

    def location(self) -> tuple[str, int | None, int | None]:
        """(path, record, offset) as errors name them: an Argoverse 2 scene is a file of its own (its `record` is
        only its position among the scenario directories of a job's task), so errors name the file alone."""
        if self.format == "av2":
            return self.path, None, None
        return self.path, self.record, self.offset


@dataclass(frozen=True)
class Scenario:
    """One scene in the canonical form (WOMD's or Argoverse 2's: `timeline` says which layout it has).

    Fields:
        scenario_id: str.
        timestamps: float64 [T] seconds.
        current_time_index: int (10 in WOMD, 49 in Argoverse 2).
        sdc_index: int, row of the self-driving car in `tracks` (-1 when missing).
        tracks: Tracks [A, T].
        tracks_to_predict: int64 [K] track rows; difficulty: int8 [K].
        objects_of_interest: int64 [M] track ids.
        map: MapElements.
        traffic_lights: TrafficLights [T, L].
        source: where the record was read from, if it was read from a file.
        timeline: the step layout of the dataset the scene comes from (schema.timeline: WOMD or AV2); its full
            layout has a future, its history-only layout is the test split's.
    """

    scenario_id: str
    timestamps: np.ndarray
    current_time_index: int
    sdc_index: int
    tracks: Tracks
    tracks_to_predict: np.ndarray
    difficulty: np.ndarray
    objects_of_interest: np.ndarray
    map: MapElements
    traffic_lights: TrafficLights
    source: SourceRef | None = field(default=None, compare=False)
    timeline: Timeline = WOMD

    @property
    def num_steps(self) -> int:
        return self.tracks.num_steps

    def validate(self) -> None:
        """Check dtypes and shapes of every part (semantic checks live in scenario/validate.py)."""
        self.tracks.validate()
        self.map.validate()
        self.traffic_lights.validate(self.tracks.num_steps)
        _check("timestamps", self.timestamps, np.float64, (self.tracks.num_steps,))
        _check("tracks_to_predict", self.tracks_to_predict, np.int64, (None,))
        _check("difficulty", self.difficulty, np.int8, self.tracks_to_predict.shape)
        _check("objects_of_interest", self.objects_of_interest, np.int64, (None,))

    def sdc_pose(self) -> np.ndarray:
        """float64 [4]: x, y, z, yaw of the SDC at the current step (world frame)."""
        i, t = self.sdc_index, self.current_time_index
        tr = self.tracks
        return np.array([tr.x[i, t], tr.y[i, t], tr.z[i, t], float(tr.heading[i, t])], dtype=np.float64)
