"""Fixtures of the metric tests: the seeded scenes of tests/fixtures/metrics/scenes.py and the official values."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "metrics"


def load_scenes() -> ModuleType:
    """The scene builders module (tests/fixtures/metrics is not a package)."""
    spec = importlib.util.spec_from_file_location("occflow_metric_scenes", FIXTURES / "scenes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def scenes() -> ModuleType:
    return load_scenes()


@pytest.fixture(scope="session")
def official() -> dict:
    """tests/fixtures/metrics/official_metrics.json (made by scripts/official_metrics/make_metric_fixtures.py)."""
    return json.loads((FIXTURES / "official_metrics.json").read_text())


@pytest.fixture(scope="session")
def built_scenes(scenes: ModuleType) -> dict:
    """name -> (true, pred) of every case, built once."""
    return {name: scenes.make_scene(name) for name in scenes.CASES}
