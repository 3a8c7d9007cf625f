"""Write in-memory samples as a complete dataset directory (shards/, manifest.parquet, metadata.json).

The rasterize pipeline builds datasets task by task from WOMD files; this is the direct path for samples already in
memory (benchmarks, tests, other tools), with the same layout and metadata.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..schema.grids import GridPreset
from .checksums import write_dataset_checksums
from .layout import sample_has_ground_truth as has_ground_truth
from .manifest import write_manifest
from .metadata import dataset_metadata, write_dataset_metadata
from .shard import shard_suffix, write_shard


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
    for k in range(0, len(samples), per_shard):
        items = list(zip(samples[k : k + per_shard], sources[k : k + per_shard]))
        rows += write_shard(fmt, root / "shards" / f"{shard_prefix}-{k // per_shard}{shard_suffix(fmt)}", items, meta)
    write_manifest(root, rows)
    write_dataset_metadata(root, meta)
    write_dataset_checksums(root)
    return root
