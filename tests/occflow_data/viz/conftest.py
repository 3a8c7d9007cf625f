"""Samples for the picture tests: synthetic scenes through the real rasterizer, at both presets."""

from __future__ import annotations

import pytest

from occflow_data.raster import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema import CHALLENGE, PAPER
from occflow_data.synth import generate_scenario


@pytest.fixture(scope="session")
def paper_sample() -> dict:
    return rasterize_sample(generate_scenario(0, 1), PAPER, RasterConfig())


@pytest.fixture(scope="session")
def challenge_sample() -> dict:
    return rasterize_sample(generate_scenario(0, 1), CHALLENGE, RasterConfig())
