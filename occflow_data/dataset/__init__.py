"""The dataset directory above the shard containers: its entry names, metadata.json (the rasterizer's part passed
in), the manifest, checksums.json, reading it back (`Dataset` / `open_dataset`, local or a prefix URL), writing
samples already in memory as one (`write_dataset`), validation and inspection.
Reading is two stages, as webdataset pipes them: `Dataset.read(i)` gives a sample's member bytes (CRC-checked,
grouped as webdataset groups a tar sample), `Dataset.decode` decodes them as the dataset's ReadPlan says
(occflow_data.format); `dataset[i]` is the two in a row. The shards themselves are occflow_data.storage."""

from .checksums import write_dataset_checksums
from .reader import Dataset, open_dataset, resolve_channels
from . import bucket_reader as _bucket_reader  # noqa: F401 - registers open_dataset's Dataset of a prefix URL
from .writer import dataset_metadata, write_dataset
from .manifest import MANIFEST_COLUMNS, read_manifest, write_manifest
from .metadata import dataset_info, read_dataset_metadata, write_dataset_metadata
from .validate import ValidationReport, validate_dataset

__all__ = [
    "MANIFEST_COLUMNS",
    "Dataset",
    "ValidationReport",
    "dataset_info",
    "dataset_metadata",
    "open_dataset",
    "read_dataset_metadata",
    "read_manifest",
    "resolve_channels",
    "validate_dataset",
    "write_dataset",
    "write_dataset_checksums",
    "write_dataset_metadata",
    "write_manifest",
]
