"""Shard containers of encoded samples (zarr v3 groups of real arrays, webdataset tars) behind one writer protocol,
and the readers of shards: a shard's members without a manifest (`iter_shard`), webdataset streams of tar shards
(`open_webdataset`). The sample format itself is occflow_data.format (its zarr codec registers with zarr on import
here too; `occflow_decoder` is its webdataset handler, re-exported below with the other public names); the dataset
directory around the shards (manifest, metadata, Dataset) is occflow_data.dataset, above this package."""

from ..format import zarr_codec  # noqa: F401  (registers the codec with zarr when occflow is imported first)
from ..format.members import decode_members as decode_sample
from ..format.members import encode_values
from ..format.wds import occflow_decoder, sample_from_webdataset
from .formats import FORMATS
from .shard import iter_shard, shard_suffix, write_shard, write_shards
from .webdataset_reader import open_webdataset

__all__ = [
    "FORMATS",
    "decode_sample",
    "encode_values",
    "iter_shard",
    "occflow_decoder",
    "open_webdataset",
    "sample_from_webdataset",
    "shard_suffix",
    "write_shard",
    "write_shards",
]
