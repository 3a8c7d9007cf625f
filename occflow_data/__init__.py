"""occflow_data: WOMD readers, rasterizer, shards and metrics for occupancy-and-flow prediction (no torch)."""

from ._version import __version__

__all__ = ["__version__", "open_dataset"]


def open_dataset(path, columns=None, channels=None, zero_others=False):
    """Open a rasterized dataset directory (zarr or webdataset, detected) as a sequence of samples; `columns`
    limits the keys, `channels` the input_2d channels read (see occflow_data.storage.open_dataset)."""
    from .storage.dataset import open_dataset as _open

    return _open(path, columns=columns, channels=channels, zero_others=zero_others)
