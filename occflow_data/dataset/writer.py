"""Write in-memory samples as a complete dataset directory (shards/, manifest.parquet, metadata.json).

The rasterize pipeline builds datasets task by task from WOMD files; this is the direct path for samples already in
memory (benchmarks, tests, other tools), with the same layout and metadata.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from ..format.members import sample_has_ground_truth as has_ground_truth
from ..raster.config import RasterConfig
from ..raster.sample import raster_metadata
from ..schema.grids import GridPreset
from .checksums import write_dataset_checksums
from .manifest import write_manifest
from .metadata import metadata_document, write_dataset_metadata
from ..storage.shard import shard_suffix, write_shards
from .names import SHARDS_DIR


def dataset_metadata(fmt: str, grid: GridPreset, raster_config: RasterConfig | Mapping | None = None,
                     counts: dict | None = None, has_ground_truth: bool = True, **extra) -> dict:
    """The full metadata document of a dataset of `fmt` shards at `grid` rasterized with `raster_config` (rasterize,
    write_dataset and the benchmarks all call it, so every writer's metadata.json says the same).

    Args:
        raster_config: the samples' RasterConfig, or its to_metadata() dict (missing keys: the defaults).
        counts: the counts section (samples, shards, ...).
        has_ground_truth: False for input-only samples (the test split): no gt_* key is listed.
        extra: keys merged last.
    """
    config = _raster_config(raster_config)
    return metadata_document(fmt, grid, raster_metadata(grid, config, has_ground_truth), counts, **extra)


def _raster_config(config: RasterConfig | Mapping | None) -> RasterConfig:
    """A RasterConfig from itself, its metadata dict (defaults for missing keys) or None (the defaults)."""
    if isinstance(config, RasterConfig):
        return config
    d = dict(config or {})
    if "gt_classes" in d:
        d["gt_classes"] = tuple(d["gt_classes"])
    return RasterConfig(**d)


def write_dataset(
    root: Path,
    fmt: str,
    samples: Sequence,
    grid: GridPreset,
    raster_meta: dict,
    per_shard: int = 32,
    shard_prefix: str = "samples",
    sources: Sequence[dict] | None = None,
) -> Path:
    """Write `samples` (SPEC §5 dicts or compact samples) as `per_shard`-sample shards `shards/<prefix>-<k>` of
    `fmt`, plus manifest, metadata and checksums.

    Args:
        raster_meta: the raster config of the samples (RasterConfig.to_metadata()), for metadata.json.
        sources: per-sample manifest fields (source_file, source_record, source_offset); default
            ("synthetic", index, 0).
    Returns:
        `root`.

    Raises:
        ValueError: some samples carry ground truth and others do not (a dataset is one or the other).
    """
    root = Path(root)
    if sources is None:
        sources = [{"source_file": "synthetic", "source_record": i, "source_offset": 0} for i in range(len(samples))]
    if len(sources) != len(samples):
        raise ValueError(f"{len(sources)} sources for {len(samples)} samples")
    with_gt = {has_ground_truth(s) for s in samples}
    if len(with_gt) > 1:
        first = next(i for i, s in enumerate(samples) if not has_ground_truth(s))
        raise ValueError(f"samples mix ground truth and none (sample {first} has none): a dataset holds samples of "
                         "one kind; write test-split samples to their own dataset")
    meta = dataset_metadata(fmt, grid, raster_meta, counts={"samples": len(samples)},
                            has_ground_truth=with_gt != {False})
    rows = []
    for _, shard_rows in write_shards(fmt, root / SHARDS_DIR, zip(samples, sources), meta, per_shard,
                                      lambda k: f"{shard_prefix}-{k}{shard_suffix(fmt)}"):
        rows += shard_rows
    write_manifest(root, rows)
    write_dataset_metadata(root, meta)
    write_dataset_checksums(root)
    return root
