"""Fixtures shared by the occflow_data tests: the sample builders of occflow_testing.samples, samples of the
challenge grid and small datasets of either format (the storage and dataset tests)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest

from occflow_data.schema import CHALLENGE
from occflow_testing import samples


@pytest.fixture(scope="session")
def builders() -> ModuleType:
    return samples


@pytest.fixture(scope="session")
def challenge_samples(builders) -> list[dict]:
    """Five challenge-grid samples: three realistic, one of arbitrary floats, one empty."""
    return [builders.realistic_sample(CHALLENGE, seed=i, num_agents=15) for i in range(3)] + [
        builders.arbitrary_float_sample(CHALLENGE, seed=7),
        builders.tiny_edge_sample(CHALLENGE),
    ]


@pytest.fixture(params=["zarr", "webdataset"])
def fmt(request) -> str:
    return request.param


@pytest.fixture
def dataset_dir(tmp_path: Path, fmt: str, builders, challenge_samples) -> Path:
    """A fresh dataset of the five challenge samples, two per shard (3 shards)."""
    return builders.write_dataset(tmp_path / "ds", fmt, challenge_samples, per_shard=2)
