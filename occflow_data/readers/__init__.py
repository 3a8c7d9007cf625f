"""WOMD readers without TensorFlow: TFRecord framing, Scenario-proto and tf.Example converters, per-file detection."""

from .scenario_proto import scenario_from_proto, scenario_to_proto
from .tf_example import scenario_from_example, scenario_to_example
from .tfrecord import Record, TFRecordWriter, iter_records, masked_crc32c
from .womd import FORMATS, detect_format, detect_record_format, iter_scenarios, read_scenarios

__all__ = [
    "FORMATS",
    "Record",
    "TFRecordWriter",
    "detect_format",
    "detect_record_format",
    "iter_records",
    "iter_scenarios",
    "masked_crc32c",
    "read_scenarios",
    "scenario_from_example",
    "scenario_from_proto",
    "scenario_to_example",
    "scenario_to_proto",
]
