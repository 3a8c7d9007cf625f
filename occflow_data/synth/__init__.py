"""Synthetic WOMD-like scenarios (deterministic per seed) and writers for both WOMD record formats."""

from .generator import LONG_STEPS, generate_long_scenario, generate_scenario, generate_scenarios
from .history_only_records import example_record_to_test_split, scenario_record_to_test_split, write_test_split_tfrecord
from .writers import FORMAT_WRITERS, write_example_tfrecord, write_scenario_tfrecord

__all__ = [
    "FORMAT_WRITERS",
    "LONG_STEPS",
    "generate_long_scenario",
    "example_record_to_test_split",
    "scenario_record_to_test_split",
    "write_test_split_tfrecord",
    "generate_scenario",
    "generate_scenarios",
    "write_example_tfrecord",
    "write_scenario_tfrecord",
]
