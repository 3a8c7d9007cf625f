"""Shards (zarr v3 groups of real arrays and webdataset tars) of encoded samples, the manifest, metadata, reading
and validation. `zarr_codec` registers the occflow codec with zarr; `wds.occflow_decoder` is the webdataset
handler."""

from ..format import zarr_codec  # noqa: F401  (registers the codec with zarr when occflow is imported first)
from ..format.members import decode_members as decode_sample
from ..format.members import encode_values
from ..format.wds import occflow_decoder, open_webdataset, sample_from_webdataset
from .checksums import write_dataset_checksums
from .dataset import Dataset, open_dataset, resolve_channels
from .dataset_writer import dataset_metadata, write_dataset
from .manifest import MANIFEST_COLUMNS, read_manifest, write_manifest
from .metadata import read_dataset_metadata, write_dataset_metadata
from .names import FORMATS
from .shard import iter_shard, shard_suffix, write_shard
from .validate import ValidationReport, validate_dataset

__all__ = [
    "FORMATS",
    "MANIFEST_COLUMNS",
    "Dataset",
    "ValidationReport",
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
