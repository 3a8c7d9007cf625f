"""Torch views of rasterized datasets: a map-style dataset, a rank- and worker-split batch stream, and the collate.

Reading goes in stages: a plan (`plan`: which samples of one or several datasets, a fraction of them, cut over epochs,
ranks and batches; torch-free) -> a DataLoader worker's share of its batches -> read (occflow_data.dataset: member
bytes) -> decode (occflow_data.format, as the dataset's ReadPlan says) -> batch.

The only occflow_data module that imports torch. Both views read through `occflow_data.dataset` (zarr or
webdataset shards, random access through the manifest's member offsets) and open the dataset lazily inside each
process, so they can be handed to DataLoader workers (they pickle as a path plus options).

Batch layout (`collate_samples`): dense keys are stacked along a new batch axis; `input_3d_coords` of the B samples
are concatenated into int32 [N, 4] = (batch, t, row, col) with `input_3d_feats` float32 [N, 6] in the same order;
`scenario_id` becomes a list of str. Read with `packed=True` (an option of the views), the raster keys (input_2d,
gt_*) come as `PackedBatch`: only their non-zero entries, a few per cent of the dense bytes (a paper-preset input_2d
is 231 MB of float32), and key "input_3d" is a `PackedVoxelBatch` (5 bytes per voxel instead of 40) in place of
input_3d_coords/input_3d_feats. DataLoader workers hand these over cheaply and `to_device` makes them the
SPEC arrays on the device that uses them.
"""

from .collate import collate_samples
from .datasets import LazyDataset, ShardDataset
from .device import to_device
from .packed import PackedBatch, PackedVoxelBatch
from .plan import SampleSet, StreamPlan, plan_epoch, select_samples, shard_sizes
from .stream import ShardBatchStream, read_batch
from .tensors import SPARSE_COORDS, SPARSE_FEATS

__all__ = [
    "LazyDataset",
    "SPARSE_COORDS",
    "SPARSE_FEATS",
    "PackedBatch",
    "PackedVoxelBatch",
    "SampleSet",
    "ShardBatchStream",
    "ShardDataset",
    "StreamPlan",
    "collate_samples",
    "plan_epoch",
    "read_batch",
    "select_samples",
    "shard_sizes",
    "to_device",
]
