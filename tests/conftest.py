"""Shared fixtures: the real WOMD sample files (read in place, skipped when absent) and a small synthetic file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# One torch / OpenMP thread in this process and every command the tests start (inherited), unless the caller set
# it: two threads on a busy 2-core machine mostly spin (docs/BENCHMARKS.md, the demo: 2.4x the CPU time of one; a
# 2-step hope-train here took 15-23 s of CPU with two threads and 3-7.5 s with one). Before anything imports torch.
os.environ.setdefault("OMP_NUM_THREADS", "1")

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


AV2_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "av2"
AV2_SCENARIO = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"


@pytest.fixture(scope="session")
def av2_scenario_dir() -> Path:
    """The real Argoverse 2 scenario directory (parquet + map json; CC BY-NC-SA 4.0, kept out of the repo); skips
    if absent."""
    d = (AV2_DIR / AV2_SCENARIO).resolve()
    if not d.is_dir() or not any(d.glob("scenario_*.parquet")) or not any(d.glob("log_map_archive_*.json")):
        pytest.skip(f"Argoverse 2 sample scenario not found in {d}")
    return d


@pytest.fixture(scope="session")
def av2_synth(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    """3 synthetic Argoverse 2 scenes (seed 0) as scenario directories, in full ("train") and cut at step 49 as the
    test split holds them ("test"), written once per session."""
    from occflow_data.synth.av2 import as_test_split, generate_av2_scene, write_av2_scene

    root = tmp_path_factory.mktemp("av2")
    scenes = [generate_av2_scene(0, i) for i in range(3)]
    return {"train": [write_av2_scene(root / "train", s) for s in scenes],
            "test": [write_av2_scene(root / "test", as_test_split(s)) for s in scenes]}
