"""Shard containers (zarr v3 groups of real arrays, webdataset tars) of encoded samples and the dataset directory
around them: manifest, metadata, checksums, reading and validation. The sample format itself is
occflow_data.format (its zarr codec registers with zarr on import here too; `occflow_decoder` is its webdataset
handler, re-exported below with the other public names)."""

from ..format import zarr_codec  # noqa: F401  (registers the codec with zarr when occflow is imported first)
from ..format.members import decode_members as decode_sample
from ..format.members import encode_values
from ..format.wds import occflow_decoder, open_webdataset, sample_from_webdataset
from .checksums import write_dataset_checksums
from .dataset import Dataset, open_dataset, resolve_channels
from . import bucket_dataset as _bucket_dataset  # noqa: F401 - registers open_dataset's Dataset of a prefix URL
from .dataset_writer import dataset_metadata, write_dataset
from .manifest import MANIFEST_COLUMNS, read_manifest, write_manifest
from .metadata import dataset_info, read_dataset_metadata, write_dataset_metadata
from .names import FORMATS
from .shard import iter_shard, shard_suffix, write_shard
from .validate import ValidationReport, validate_dataset

__all__ = [
    "FORMATS",
    "MANIFEST_COLUMNS",
    "Dataset",
    "ValidationReport",
    "dataset_info",
    "dataset_metadata",
    "decode_sample",
    "encode_values",
    "iter_shard",
    "occflow_decoder",
    "open_dataset",
    "open_webdataset",
    "read_dataset_metadata",
    "read_manifest",
    "resolve_channels",
    "sample_from_webdataset",
    "shard_suffix",
    "validate_dataset",
    "write_dataset",
    "write_dataset_checksums",
    "write_dataset_metadata",
    "write_manifest",
    "write_shard",
]
