"""Small real datasets for the training and prediction tests: synthetic scenes, rasterized, written as shards.

Built the way the rasterize pipeline builds them (rasterize_sample -> write_shard -> manifest + metadata.json), so
the tests read real zarr / webdataset shards from disk. Tests import it as `from occflow_testing import train_data`.
"""

from __future__ import annotations

from pathlib import Path

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema import get_grid
from occflow_data.dataset import write_dataset as _write_dataset
from occflow_data.synth import generate_scenarios


def rasterized_samples(n: int, seed: int, grid: str = "challenge") -> list[dict]:
    """`n` synthetic scenes (generate_scenarios(n, seed)) rasterized at `grid`."""
    g = get_grid(grid)
    return [rasterize_sample(s, g, RasterConfig()) for s in generate_scenarios(n, seed=seed)]


def write_dataset(
    out: Path, samples: list[dict], fmt: str = "zarr", grid: str = "challenge", per_shard: int = 2
) -> Path:
    """Write `samples` as a dataset directory of `per_shard`-sample shards of `fmt`; returns `out`."""
    return _write_dataset(Path(out), fmt, samples, get_grid(grid), RasterConfig().to_metadata(), per_shard, "synth")
