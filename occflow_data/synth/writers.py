"""Write canonical scenarios as WOMD TFRecord files of either record format."""

from __future__ import annotations

import os
from collections.abc import Iterable

from ..readers.scenario_proto import scenario_to_proto
from ..readers.tf_example import scenario_to_example
from ..readers.tfrecord import TFRecordWriter
from ..scenario.scenario import Scenario


def write_scenario_tfrecord(path: str | os.PathLike, scenarios: Iterable[Scenario]) -> int:
    """Write one `waymo.open_dataset.Scenario` record per scenario (atomically); returns the record count."""
    with TFRecordWriter(path) as w:
        for s in scenarios:
            w.write(scenario_to_proto(s).SerializeToString())
        return w.num_records


def write_example_tfrecord(path: str | os.PathLike, scenarios: Iterable[Scenario]) -> int:
    """Write one WOMD motion tf.Example record per scenario (atomically); returns the record count."""
    with TFRecordWriter(path) as w:
        for s in scenarios:
            w.write(scenario_to_example(s).SerializeToString())
        return w.num_records


FORMAT_WRITERS = {"scenario": write_scenario_tfrecord, "tf_example": write_example_tfrecord}
