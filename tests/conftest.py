"""Shared fixtures: the real WOMD sample files (read in place, skipped when absent) and a small synthetic file."""

from __future__ import annotations

from pathlib import Path

import pytest

# the loopback S3 server, a bucket per test and the fault-injecting proxy (tests/occflow_testing/object_store.py)
pytest_plugins = ("occflow_testing.object_store",)

WOMD_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "womd"
SCENARIO_FILE = "motion_data_one_scenario.tfrecord"
EXAMPLE_FILE = "motion_data_one_example.tfrecord"


@pytest.fixture(scope="session")
def womd_dir() -> Path:
    """The directory of the real WOMD sample files (their licence keeps them out of the repo); skips if absent."""
    if not (WOMD_DIR / SCENARIO_FILE).is_file() or not (WOMD_DIR / EXAMPLE_FILE).is_file():
        pytest.skip(f"WOMD sample files not found in {WOMD_DIR.resolve()}")
    return WOMD_DIR.resolve()


@pytest.fixture(scope="session")
def scenario_file(womd_dir: Path) -> Path:
    """The real one-scenario Scenario-proto TFRecord (id 637f20cafde22ff8)."""
    return womd_dir / SCENARIO_FILE


@pytest.fixture(scope="session")
def example_file(womd_dir: Path) -> Path:
    """The real one-scenario tf.Example TFRecord (id a3bb37c25ce56418)."""
    return womd_dir / EXAMPLE_FILE


@pytest.fixture(scope="session")
def synth_tfrecord(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Scenario-proto TFRecord of 4 synthetic WOMD-like scenes (seed 0), written once per test session."""
    from occflow_data.synth import generate_scenarios, write_scenario_tfrecord

    path = tmp_path_factory.mktemp("synth") / "synth_scenario.tfrecord"
    write_scenario_tfrecord(path, generate_scenarios(4, seed=0))
    return path
