"""Synthetic WOMD-like scenarios (deterministic per seed) and writers for both WOMD record formats."""

from .generator import generate_scenario, generate_scenarios
from .writers import FORMAT_WRITERS, write_example_tfrecord, write_scenario_tfrecord

__all__ = [
    "FORMAT_WRITERS",
    "generate_scenario",
    "generate_scenarios",
    "write_example_tfrecord",
    "write_scenario_tfrecord",
]
