"""What one WOMD record may hold, at most: the readers check these counts before the costly parts of parsing, so a
crafted record (millions of empty map features, a track of millions of states) is rejected in bounded time and
memory with a reason, instead of after gigabytes. Every limit is far above what WOMD records hold (docs/BAD_INPUT.md).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RecordLimits:
    """Upper bounds per record (a record over any of them is rejected with a reason naming the limit).

    Fields (what WOMD holds in brackets):
        record_bytes: payload bytes of one TFRecord frame, checked on its length field before it is read
            [about 1 MB per Scenario of 91 steps, a few MB at 200 steps; 1.2 MB per tf.Example].
        steps: timestamps (states per track) [91; 11 in the test split; 200 in training_20s].
        tracks: tracks of a Scenario, agent slots of a tf.Example [a few hundred; 128 slots].
        states: states of all tracks together [tens of thousands].
        map_features: map features of a Scenario [hundreds to a few thousand].
        map_points: map points of all features, roadgraph samples of a tf.Example [tens of thousands; 20,000].
        light_slots: traffic-light lane states in one step [a few dozen; 16 slots].
        example_features: feature keys of a tf.Example [about 100].
        top_level_fields: fields of the top-level message, counted before it is parsed (unknown ones included).
    """

    record_bytes: int = 256 << 20  # a v1.2+ Scenario with lidar (field 12) is several MB; room for 10x more
    steps: int = 1000
    tracks: int = 4096
    states: int = 500_000
    map_features: int = 100_000
    map_points: int = 2_000_000
    light_slots: int = 1024
    example_features: int = 4096
    top_level_fields: int = 120_000


LIMITS = RecordLimits()
