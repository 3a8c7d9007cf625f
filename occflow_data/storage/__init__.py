"""Shards (zarr v3 stores and webdataset tars) of encoded samples, the manifest, metadata, reading and validation."""

from .dataset import Dataset, open_dataset
from .dataset_writer import write_dataset
from .encoding import decode_sample, encode_sample
from .manifest import MANIFEST_COLUMNS, read_manifest, write_manifest
from .metadata import dataset_metadata, read_dataset_metadata, write_dataset_metadata
from .shard import FORMATS, iter_shard, shard_suffix, write_shard
from .validate import ValidationReport, validate_dataset

__all__ = [
    "FORMATS",
    "MANIFEST_COLUMNS",
    "Dataset",
    "ValidationReport",
    "dataset_metadata",
    "decode_sample",
    "encode_sample",
    "iter_shard",
    "open_dataset",
    "read_dataset_metadata",
    "read_manifest",
    "shard_suffix",
    "validate_dataset",
    "write_dataset",
    "write_dataset_metadata",
    "write_manifest",
    "write_shard",
]
