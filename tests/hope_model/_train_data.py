"""Small real datasets for the training and prediction tests: synthetic scenes, rasterized, written as shards.

Built the way the rasterize pipeline builds them (rasterize_sample -> write_shard -> manifest + metadata.json), so
the tests read real zarr / webdataset shards from disk. Load this module with `load_helper()` in a test file.
"""

from __future__ import annotations

from pathlib import Path

from occflow_data.raster.config import RasterConfig
from occflow_data.raster.sample import rasterize_sample
from occflow_data.schema import get_grid
from occflow_data.storage import (
    dataset_metadata,
    shard_suffix,
    write_dataset_metadata,
    write_manifest,
    write_shard,
)
from occflow_data.synth import generate_scenarios


def rasterized_samples(n: int, seed: int, grid: str = "challenge") -> list[dict]:
    """`n` synthetic scenes (generate_scenarios(n, seed)) rasterized at `grid`."""
    g = get_grid(grid)
    return [rasterize_sample(s, g, RasterConfig()) for s in generate_scenarios(n, seed=seed)]


def write_dataset(out: Path, samples: list[dict], fmt: str = "zarr", grid: str = "challenge", per_shard: int = 2) -> Path:
    """Write `samples` as a dataset directory of `per_shard`-sample shards of `fmt`; returns `out`."""
    out = Path(out)
    g = get_grid(grid)
    meta = dataset_metadata(fmt, g, RasterConfig().to_metadata(), counts={"samples": len(samples)})
    rows = []
    for k in range(0, len(samples), per_shard):
        items = [(s, {"source_file": "synthetic", "source_record": k + i, "source_offset": 0})
                 for i, s in enumerate(samples[k : k + per_shard])]
        rows += write_shard(fmt, out / "shards" / f"synth-{k // per_shard}{shard_suffix(fmt)}", items, meta)
    write_manifest(out, rows)
    write_dataset_metadata(out, meta)
    return out
