"""The dataset manifest: one parquet row per sample (where it came from, where it is, its checksums)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..atomic import atomic_path
from ..errors import ShardError
from .names import MANIFEST_NAME


# Columns every row has; callers may add more (kept, types inferred).
MANIFEST_COLUMNS = pa.schema(
    [
        ("scenario_id", pa.string()),
        ("source_file", pa.string()),
        ("source_record", pa.int64()),
        ("source_offset", pa.int64()),
        ("shard", pa.string()),  # path relative to the dataset directory, e.g. "shards/t-0.zarr"
        ("index_in_shard", pa.int64()),
        ("byte_size", pa.int64()),  # encoded bytes of the sample (its members)
        ("checksum", pa.int64()),  # CRC-32C of the sample's members concatenated in member order
        ("num_agents", pa.int64()),
        ("num_voxels", pa.int64()),
        ("has_ground_truth", pa.bool_()),  # the sample carries gt_* keys (False: test split, inputs only)
        ("member_names", pa.list_(pa.string())),
        ("member_files", pa.list_(pa.string())),  # the file of each member, relative to the dataset directory
        ("member_offsets", pa.list_(pa.int64())),  # offset of each member in its file
        ("member_sizes", pa.list_(pa.int64())),
        ("member_checksums", pa.list_(pa.int64())),  # CRC-32C of each member
        ("shard_files", pa.string()),  # JSON [[path relative to the shard's parent, size, CRC-32C], ...]
    ]
)


def rows_to_table(rows: Iterable[dict] | pa.Table) -> pa.Table:
    """A manifest table from rows (dicts as write_shard returns), with the fixed column types first."""
    if isinstance(rows, pa.Table):
        return rows
    rows = list(rows)
    fixed = {f.name for f in MANIFEST_COLUMNS}
    extra = sorted({k for r in rows for k in r} - fixed)
    arrays = [pa.array([r.get(f.name) for r in rows], f.type) for f in MANIFEST_COLUMNS]
    names = [f.name for f in MANIFEST_COLUMNS]
    for k in extra:
        arrays.append(pa.array([r.get(k) for r in rows]))
        names.append(k)
    return pa.Table.from_arrays(arrays, names=names)


def write_manifest(out_dir: Path, rows: Iterable[dict] | pa.Table, filename: str = MANIFEST_NAME) -> Path:
    """Write `out_dir/filename` atomically (occflow_data.atomic); returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / filename
    with atomic_path(path) as tmp:
        pq.write_table(rows_to_table(rows), tmp, write_page_checksum=True)
    return path


def read_manifest(directory: Path, filename: str = MANIFEST_NAME) -> pa.Table:
    """The manifest of a dataset directory; ShardError if it is missing or unreadable."""
    path = Path(directory) / filename
    try:
        return pq.read_table(path, page_checksum_verification=True)
    except FileNotFoundError:
        raise ShardError("dataset has no manifest", path) from None
    except (pa.ArrowException, OSError) as e:
        raise ShardError(f"unreadable manifest: {e}", path) from e
