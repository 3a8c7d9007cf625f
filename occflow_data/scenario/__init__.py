"""The canonical scenario model."""

from .scenario import MapElements, Scenario, SourceRef, TrafficLights, Tracks
from ..schema.womd import MapKind, ObjectType, RoadgraphType, TrafficLightState, kind_of_roadgraph_type

__all__ = [
    "MapElements",
    "MapKind",
    "ObjectType",
    "RoadgraphType",
    "Scenario",
    "SourceRef",
    "TrafficLightState",
    "TrafficLights",
    "Tracks",
    "kind_of_roadgraph_type",
]
