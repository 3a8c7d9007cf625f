"""History-only records cut from full ones: what WOMD's `testing` split holds (input-only scenes, no future), made
from any training/validation file.

WOMD's test split (the leaderboard's input) ships Scenario protos of only the 11 history + current steps
(current_time_index 10) and tf.Examples that keep the 91-step layout with every future field -1 and valid 0.
These functions cut a full record of either format to that layout at the proto level (the readers are not
involved), so a validation file can rehearse the whole submission path, and tests can check that a cut record
gives exactly the inputs of the full one.
"""

from __future__ import annotations

import os

from ..readers.protos import example_pb2, scenario_pb2
from ..readers.tfrecord import TFRecordWriter, iter_records
from ..readers.womd import Format, detect_format
from ..schema.grids import NUM_HISTORY_STEPS

_FUTURE_PREFIXES = ("state/future/", "traffic_light_state/future/")


def scenario_record_to_test_split(data: bytes) -> bytes:
    """A Scenario record cut to its first 11 steps: every track's states, the dynamic map states and timestamps.

    Fields this package does not declare (lidar, camera tokens) are kept as they were.
    """
    msg = scenario_pb2.Scenario.FromString(data)
    del msg.timestamps_seconds[NUM_HISTORY_STEPS:]
    del msg.dynamic_map_states[NUM_HISTORY_STEPS:]
    for track in msg.tracks:
        del track.states[NUM_HISTORY_STEPS:]
    return msg.SerializeToString()


def example_record_to_test_split(data: bytes) -> bytes:
    """A tf.Example record with every future feature invalid: `.../future/valid` 0, every other future value -1."""
    ex = example_pb2.Example.FromString(data)
    for key, feature in ex.features.feature.items():
        if not key.startswith(_FUTURE_PREFIXES):
            continue
        kind = feature.WhichOneof("kind")
        if kind not in ("float_list", "int64_list"):
            continue
        values = getattr(feature, kind).value
        fill = 0 if key.endswith("/valid") else -1
        values[:] = [fill] * len(values)
    return ex.SerializeToString()


CUTTERS = {"scenario": scenario_record_to_test_split, "tf_example": example_record_to_test_split}


def write_test_split_tfrecord(src: str | os.PathLike, dst: str | os.PathLike, fmt: Format | None = None) -> int:
    """Write the test-split form of every record of `src` (either format, detected) to `dst`; returns the count."""
    cut = CUTTERS[fmt or detect_format(src)]
    with TFRecordWriter(dst) as w:
        for record in iter_records(src):
            w.write(cut(record.data))
        return w.num_records
