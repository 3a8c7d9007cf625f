"""Fixtures of the metric tests: the seeded scenes of occflow_testing.metric_scenes and the official values."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType

import pytest
from occflow_testing import metric_scenes

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "metrics"


@pytest.fixture(scope="session")
def scenes() -> ModuleType:
    return metric_scenes


@pytest.fixture(scope="session")
def official() -> dict:
    """tests/fixtures/metrics/official_metrics.json (made by scripts/official_metrics/make_metric_fixtures.py)."""
    return json.loads((FIXTURES / "official_metrics.json").read_text())


@pytest.fixture(scope="session")
def built_scenes(scenes: ModuleType) -> dict:
    """name -> (true, pred) of every case, built once."""
    return {name: scenes.make_scene(name) for name in scenes.CASES}
