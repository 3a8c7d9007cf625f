"""Shards (zarr v3 groups of real arrays and webdataset tars) of encoded samples, the manifest, metadata, reading
and validation. `zarr_codec` registers the occflow codec with zarr; `wds.occflow_decoder` is the webdataset
handler."""

from . import zarr_codec  # noqa: F401  (registers the codec with zarr when occflow is imported first)
from .checksums import write_dataset_checksums
from .dataset import Dataset, open_dataset, resolve_channels
from . import bucket_dataset as _bucket_dataset  # noqa: F401 - registers open_dataset's Dataset of a prefix URL
from .dataset_writer import write_dataset
from .layout import decode_members as decode_sample
from .layout import encode_values
from .manifest import MANIFEST_COLUMNS, read_manifest, write_manifest
from .metadata import dataset_metadata, read_dataset_metadata, write_dataset_metadata
from .shard import FORMATS, iter_shard, shard_suffix, write_shard
from .validate import ValidationReport, validate_dataset
from .wds import occflow_decoder, open_webdataset, sample_from_webdataset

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
